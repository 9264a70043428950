"""SolverConfig validation: a bad value is refused with its field name."""

from __future__ import annotations

import pytest

from geomanip.errors import ConfigError
from geomanip.solver.config import POLISH_MODES, SolverConfig


@pytest.mark.parametrize(
    ("field", "value"),
    [("alpha", -0.1), ("smoothing_m", 0.0), ("max_restarts", 0), ("n_control_points", -1),
     ("workspace_low", (0.0, 0.0)), ("ftol", -1.0)],
)  # fmt: skip
def test_invalid_values_name_the_field(field, value) -> None:
    with pytest.raises(ConfigError, match=field):
        SolverConfig(**{field: value})


def test_invalid_polish_lists_the_modes() -> None:
    with pytest.raises(ConfigError) as exc:
        SolverConfig(polish="sometimes")
    assert all(m in str(exc.value) for m in POLISH_MODES)


def test_defaults_are_the_papers() -> None:
    cfg = SolverConfig()
    assert cfg.alpha == 0.02 and cfg.beta == 0.075 and cfg.n_control_points == 8
