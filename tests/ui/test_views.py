"""The page's texts read as ``scanvib analyze`` prints them; the figures draw the poles."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("bokeh")

from scanvib.cli import main
from scanvib.ui import live, views
from scanvib.ui.state import Choice, compose, rig_from_preset


def test_lines_are_the_lines_analyze_prints(tmp_path, capsys) -> None:
    rig = rig_from_preset("mems")
    done = compose(rig, Choice.of(rig.config)._replace(beta=90.0, duration=3.0))
    path = tmp_path / "d.toml"
    from scanvib.ui.state import design_toml

    path.write_text(design_toml(done), encoding="utf-8")
    assert main(["analyze", "--config", str(path), "--json", str(tmp_path / "a.json")]) == 0
    printed = capsys.readouterr().out.splitlines()
    a = live.live_analysis(done, cycle="orbit")
    lines = views.analysis_lines(a)
    assert lines[0] in printed  # the dominant pole, character for character
    assert lines[1] in printed  # stable: True (max Re p = ... 1/s)
    assert lines[-1] in printed  # the limit-cycle line
    margins = next(line for line in lines if line.startswith("margins"))
    assert printed[2] == margins.split("; delay")[0]  # the page adds the delay margin
    assert f"spectral radius {a.spectral_radius:.6g}" in " ".join(lines)


def test_figures_draw_every_pole() -> None:
    rig = rig_from_preset("mems")
    a = live.live_analysis(compose(rig, Choice.of(rig.config)), cycle=None)
    figs = views.make_figures()
    views.show_analysis(figs, a)
    drawn = np.array(figs.s_poles.data["re"]) + 1j * np.array(figs.s_poles.data["im"])
    assert np.allclose(np.sort_complex(drawn), np.sort_complex(a.s_poles))
    assert len(figs.z_poles.data["re"]) == a.z_poles.size and figs.z_plane.visible
    r = np.hypot(figs.z_poles.data["re"], figs.z_poles.data["im"])
    assert r.max() == pytest.approx(a.spectral_radius, rel=1e-12)
