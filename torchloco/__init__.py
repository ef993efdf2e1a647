"""torchloco: visual locomotion with cross-modal supervision, on TorchRL and Newton."""

__version__ = "0.1.0"
