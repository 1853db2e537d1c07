"""Built-in datasets: ``pendulum``, ``file``, ``sta``."""
