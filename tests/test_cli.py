"""Every entry point of the ``kgcop`` command answers ``--help`` with its own options (smoke test of each
subcommand module: a console script that imports a missing module fails here)."""
from __future__ import annotations

import pytest

from kgcop.cli import COMMANDS, main


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_subcommand_help_lists_its_options(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: kgcop {command}")
    assert "options:" in out and "--" in out.split("options:", 1)[1]


def test_no_command_prints_usage_and_exits_2(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_demo_only_takes_keys_and_prefixes_and_refuses_unknown_ones(capsys):
    from kgcop.cli.demo import select_experiments
    from kgcop.tools.experiments import EXPERIMENTS

    assert [e.key for e in select_experiments("exp1", EXPERIMENTS)] == ["exp1_progress_first", "exp1_safety_first"]
    assert [e.key for e in select_experiments("exp3_goal_change,exp2", EXPERIMENTS)] == \
        ["exp2_injected_areas", "exp3_goal_change"]
    assert main(["demo", "--only", "exp9"]) == 2
    err = capsys.readouterr().err
    assert "exp9" in err and "exp1_progress_first" in err and "Traceback" not in err


def test_help_texts_carry_no_rest_markup(capsys):
    from kgcop.cli import COMMANDS
    for name in COMMANDS:
        with pytest.raises(SystemExit):
            main([name, "--help"])
        out = capsys.readouterr().out
        assert "``" not in out and ":func:" not in out and ":class:" not in out, name


def test_format_json_answers_in_json_on_errors_too(tmp_path, capsys):
    import json
    assert main(["cop", "--map", str(tmp_path / "missing.geojson"), "--behaviors", str(tmp_path / "b.ttl"),
                 "--robot", "1,2,0", "--format", "json"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert out["exit_code"] == 2 and "missing.geojson" in out["error"]["file"] and out["error"]["message"]
