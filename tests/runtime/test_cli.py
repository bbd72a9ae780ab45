"""`genex-companion run` and `plot` at the edge: bad input is exit 2 with one clear line."""

from __future__ import annotations

from genex_companion.cli import main

MISSION = "config/missions/paper-2d-two.yaml"


def test_run_with_a_missing_mission_is_exit_2(capsys):
    assert main(["run", "--mission", "nope.yaml"]) == 2
    assert "nope.yaml: cannot read the file" in capsys.readouterr().err


def test_run_with_a_bad_url_is_exit_2(capsys):
    assert main(["run", "--mission", MISSION, "--connect", "bogus:1"]) == 2
    assert "connection URL 'bogus:1'" in capsys.readouterr().err


def test_run_with_a_bad_config_names_the_field(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("tick: {rate_hz: 0}\n")
    assert main(["run", "--mission", MISSION, "--config", str(cfg)]) == 2
    assert "tick.rate_hz: expected a rate between 1 and 1000 Hz" in capsys.readouterr().err


def test_plot_draws_a_truth_csv(tmp_path, capsys):
    # GIVEN a truth CSV of a flight north then curving east at 3 m/s, 10 m up, in OFFBOARD
    import math

    rows = ["t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed"]
    for k in range(1000):
        t = 0.02 * k
        a = min(t / 20.0, 1.0) * math.pi / 2  # heading from north toward east
        n, e = 45.0 * math.sin(a), 25.0 * (1 - math.cos(a))
        rows.append(
            f"{t:.2f},{n:.3f},{e:.3f},-10.0,{3 * math.cos(a):.3f},"
            f"{3 * math.sin(a):.3f},0.0,OFFBOARD,1"
        )
    truth = tmp_path / "truth.csv"
    truth.write_text("\n".join(rows) + "\n")
    out = tmp_path / "p.png"
    # WHEN plotted (the route re-planned from where the flown part starts)
    code = main(["plot", str(truth), "--mission", MISSION, "--out", str(out)])
    # THEN a PNG is written and the pass distance is reported
    assert code == 0 and out.stat().st_size > 10_000
    assert "miss" in capsys.readouterr().out


def test_plot_of_a_file_that_is_not_a_log_is_exit_2(tmp_path, capsys):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n")
    assert main(["plot", str(bad), "--mission", MISSION, "--out", str(tmp_path / "p.png")]) == 2
    assert "not a truth CSV" in capsys.readouterr().err


def test_run_with_an_unwritable_tlog_is_exit_2(tmp_path, capsys):
    # GIVEN a --tlog path that is a directory  WHEN run  THEN one line naming --tlog, exit 2
    assert main(["run", "--mission", MISSION, "--tlog", str(tmp_path)]) == 2
    assert f"--tlog {tmp_path}: " in capsys.readouterr().err
