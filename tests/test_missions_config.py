"""The ``[missions]`` config keys: how a mission holds and how much water a station needs."""

from __future__ import annotations

import pytest
from test_config import GOOD, _write

from geocage.config import load_config
from geocage.errors import InputError


def test_missions_defaults_hold_until_released_and_one_metre_of_water(tmp_path):
    cfg = load_config(_write(tmp_path, GOOD))
    assert cfg.missions.hold_s is None
    assert cfg.missions.min_water_m == 1.0


def test_missions_keys_load_and_override(tmp_path):
    cfg = load_config(_write(tmp_path, GOOD + "\n[missions]\nhold_s = 7200\nmin_water_m = 2.5\n"))
    assert (cfg.missions.hold_s, cfg.missions.min_water_m) == (7200.0, 2.5)
    cfg = load_config(_write(tmp_path, GOOD), overrides=["missions.hold_s=0", "missions.min_water_m=0"])
    assert (cfg.missions.hold_s, cfg.missions.min_water_m) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("missions.hold_s=70000", r"missions\.hold_s = 70000 is not in \[0, 65535\]; give the seconds"),
        ("missions.hold_s=-1", r"missions\.hold_s = -1 is not in \[0, 65535\]"),
        ("missions.hold_s=nan", r"missions\.hold_s = nan is not a finite number"),
        ("missions.hold_s=inf", r"missions\.hold_s = inf is not a finite number"),
        ('missions.hold_s="long"', r"missions\.hold_s = 'long' is not a number"),
        ("missions.min_water_m=-0.5", r"missions\.min_water_m = -0.5 is not in \[0, 1000\)"),
        ("missions.min_water_m=inf", r"missions\.min_water_m = inf is not a finite number"),
        ("missions.depth_m=3", r"missions\.depth_m is not a known key; use one of hold_s, min_water_m"),
    ],
)
def test_bad_missions_values_name_the_key(tmp_path, setting, message):
    with pytest.raises(InputError, match=message):
        load_config(_write(tmp_path, GOOD), overrides=[setting])
