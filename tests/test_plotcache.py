"""A calibration's plot is drawn once per content and copied on a rerun that shows it again."""

from __future__ import annotations

import pytest
from potatodem import plotcache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("POTATODEM_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _drawer(calls):
    def draw(payload, path):
        calls.append(payload)
        path.write_bytes(repr(sorted(payload.items())).encode())

    return draw


def test_the_same_parts_are_drawn_once_and_copied_after(cache, tmp_path):
    calls = []
    result = {"fit": {"r2": 0.99}, "engine": {"loop_time_s": 4.2}}
    first = tmp_path / "a" / "plot.png"
    assert not plotcache.cached_plot("demo", result, ("fit",), first, _drawer(calls))
    # another run's timings are not in the picture: still a hit
    result["engine"]["loop_time_s"] = 5.0
    second = tmp_path / "b" / "plot.png"
    assert plotcache.cached_plot("demo", result, ("fit",), second, _drawer(calls))
    assert len(calls) == 1 and calls[0] == {"fit": {"r2": 0.99}}
    assert second.read_bytes() == first.read_bytes()
    assert list((cache / "plots").glob("*.png"))


def test_a_changed_part_or_plot_is_drawn_anew(cache, tmp_path):
    calls = []
    plot = tmp_path / "plot.png"
    plotcache.cached_plot("demo", {"fit": 1}, ("fit",), plot, _drawer(calls))
    plotcache.cached_plot("demo", {"fit": 2}, ("fit",), plot, _drawer(calls))
    plotcache.cached_plot("other", {"fit": 2}, ("fit",), plot, _drawer(calls))
    assert len(calls) == 3
    assert plot.read_bytes() == repr([("fit", 2)]).encode()


def test_a_part_the_plot_reads_and_the_key_lacks_is_an_error_not_a_stale_picture(cache, tmp_path):
    def draw(payload, path):
        path.write_bytes(str(payload["sweep"]).encode())

    with pytest.raises(KeyError):
        plotcache.cached_plot("demo", {"fit": 1, "sweep": 2}, ("fit",), tmp_path / "p.png", draw)
