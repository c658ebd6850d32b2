"""LEAPT: latent emission-augmented perspective-taking world models (PyTorch, tensors only)."""

__version__ = "0.1.0"
