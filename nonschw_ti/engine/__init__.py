"""The engine: Taichi's runtime (``runtime``), kernel assembly from the composer and the
indicator hooks (``kernel``), the history rows (``history``) and the launch loop with its CPU
thread mapping (``batch``)."""
