"""One measurement in a process of its own: ``python -m bench.worker '<json job>'``.

Prints one JSON line: the job's result plus ``peak_mb`` (this process's peak resident memory)
and ``threads`` (torch's intra-op threads at the end, to check every impl used the same).
"""

from __future__ import annotations

import json
import resource
import sys


def run(job: dict) -> dict:
    import torch

    from ddpg.run.process import prepare_training_process

    torch.set_num_threads(job["threads"])
    prepare_training_process(job.get("members", 1))  # for every impl alike, as ddpg-tui's own processes do
    if job["kind"] == "memory":
        from bench import memory

        out = memory.measure(job["env"], job["buffer"], job["strategy"], job.get("seed", 0))
    elif job["kind"] == "big":
        from bench import big

        out = big.measure(job["buffer"], job["strategy"], job["folder"], job.get("reps", 2_000))
    elif job["kind"] == "big-load":
        from bench import big

        out = big.measure_load(job["folder"])
    elif job["kind"] == "batching":
        from bench.population import measure_batching

        out = measure_batching(job["env"], job["members"], rounds=job["rounds"], updates=job["updates"])
    elif job["kind"] == "population":
        from bench.population import measure_population, population_case

        case = population_case(job["env"], job["skip"], job["window"])
        out = measure_population(case, job["members"], job["threads"], job["device"])
    else:
        from bench.impls import IMPLS, Case
        from bench.settings import Settings

        case = Case(**{**job["case"], "settings": Settings(**job["settings"])})
        out = IMPLS[case.impl].measure(case, job["threads"])
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {**out, "peak_mb": peak_kb / 1024, "threads": torch.get_num_threads()}


if __name__ == "__main__":
    print(json.dumps(run(json.loads(sys.argv[1]))))
