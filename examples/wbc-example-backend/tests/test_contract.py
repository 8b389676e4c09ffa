"""The example backend honours wbc's backend contract."""

from wbc_example_backend import MinimumNormBackend

from wbc.testing import BackendContract


class TestMinimumNorm(BackendContract):
    def make_backend(self) -> MinimumNormBackend:
        return MinimumNormBackend()
