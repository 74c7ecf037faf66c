"""The USB adapter's latency timer: read from sysfs, and the warning with its fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from flm_driver.hub_bus import HubBus, latency_warning, usb_latency_timer_ms


def fake_adapter(tmp_path: Path, latency: int) -> tuple[Path, Path]:
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB0").mkdir(parents=True)
    (sysfs / "ttyUSB0" / "latency_timer").write_text(f"{latency}\n")
    dev = tmp_path / "ttyUSB0"
    dev.touch()
    link = tmp_path / "flm_servo"
    link.symlink_to(dev)
    return link, sysfs


@pytest.mark.parametrize(("latency", "warns"), [(1, False), (16, True), (2, True)])
def test_a_slow_latency_timer_warns_with_the_fix(tmp_path: Path, latency: int,
                                                  warns: bool) -> None:
    link, sysfs = fake_adapter(tmp_path, latency)
    assert usb_latency_timer_ms(str(link), sysfs) == latency
    warning = latency_warning(str(link), sysfs)
    assert (warning is not None) == warns
    if warns:
        assert f"latency_timer is {latency} ms" in warning
        assert f"echo 1 | sudo tee {sysfs}/ttyUSB0/latency_timer" in warning
        assert "99-flm-u2d2.rules" in warning


def test_a_port_that_is_no_usb_adapter_has_no_latency_timer(tmp_path: Path) -> None:
    assert usb_latency_timer_ms("/dev/pts/0", tmp_path) is None
    assert latency_warning("/dev/pts/0", tmp_path) is None


@pytest.mark.parametrize(("kwargs", "match"), [({"baud": 4500000}, "baud"),
                                               ({"servo_id": 253}, "servo id"),
                                               ({"model": "xm430"}, "model")])
def test_bad_bus_settings_are_refused_up_front(kwargs: dict, match: str) -> None:
    args = {"port": "/dev/null", "baud": 1000000, "servo_id": 1, **kwargs}
    with pytest.raises(ValueError, match=match):
        HubBus(**args)
