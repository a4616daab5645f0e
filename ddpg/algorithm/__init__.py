"""The algorithm: the DDPG update (autograd and fused), its networks, exploration noise and the device it runs on."""
