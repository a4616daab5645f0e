"""``ddpg.algorithm.stacked.product``: a batched ``bias + a @ b`` whatever form it takes (a thin
product as rows, an outer product as a multiply, the rest as torch's batched product)."""

from __future__ import annotations

import pytest
import torch

from ddpg.algorithm.stacked import product

# (members, rows, inner, columns): thin ones (a last layer's forward and weight gradient), outer
# products (the input gradient below a one-column layer), one-member one-column (torch's
# matrix-vector kernel), and wide or short ones that stay torch's batched product.
SHAPES = [(2, 256, 256, 1), (3, 256, 64, 4), (1, 256, 256, 6), (2, 64, 256, 12), (1, 256, 256, 1),
          (2, 256, 1, 256), (1, 256, 1, 256), (3, 256, 256, 13), (2, 63, 256, 4), (1, 1, 256, 4),
          (2, 256, 4, 256), (1, 300, 7, 2)]


@pytest.mark.parametrize("members,rows,inner,columns", SHAPES)
@pytest.mark.parametrize("with_bias", [False, True])
@pytest.mark.parametrize("into_out", [False, True])
def test_product_is_the_batched_product(members, rows, inner, columns, with_bias, into_out):
    g = torch.Generator().manual_seed(members * 1000 + rows + inner + columns)
    a = torch.randn(members, rows, inner, generator=g, dtype=torch.float64)
    b = torch.randn(members, inner, columns, generator=g, dtype=torch.float64)
    bias = torch.randn(members, 1, columns, generator=g, dtype=torch.float64) if with_bias else None
    expected = torch.baddbmm(bias, a, b) if with_bias else torch.bmm(a, b)
    out = torch.full((members, rows, columns), float("nan"), dtype=torch.float64) if into_out else None
    got = product(a.float(), b.float(), None if bias is None else bias.float(),
                  None if out is None else out.float())
    assert got.shape == (members, rows, columns)
    torch.testing.assert_close(got.double(), expected, rtol=1e-5, atol=1e-4)


def test_product_writes_into_out_and_returns_it_for_every_form():
    for members, rows, inner, columns in SHAPES:
        a, b = torch.randn(members, rows, inner), torch.randn(members, inner, columns)
        out = torch.full((members, rows, columns), float("nan"))
        assert product(a, b, out=out) is out
        torch.testing.assert_close(out, torch.bmm(a, b), rtol=1e-5, atol=1e-4)


def test_a_transposed_operand_is_read_as_it_is():
    # The weight gradient's form: a = x^T, a view; the input gradient's: b = w^T.
    x, g, w = torch.randn(2, 256, 256), torch.randn(2, 256, 4), torch.randn(2, 256, 4)
    torch.testing.assert_close(product(x.transpose(1, 2), g), torch.bmm(x.transpose(1, 2).contiguous(), g),
                               rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(product(g, w.transpose(1, 2)), torch.bmm(g, w.transpose(1, 2).contiguous()),
                               rtol=1e-5, atol=1e-4)
