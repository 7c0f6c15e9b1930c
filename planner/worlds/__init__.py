"""Worlds from outside the sandbox: real coastlines (`coast`) and, after the move the
integrator makes, the seeded generators and MovingAI maps."""
