"""auvsim: a MuJoCo REMUS 100 and the thesis plants under continuous-time MPC."""

__version__ = "0.1.0"
