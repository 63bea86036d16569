"""mpeds.cli: the binary's verbs in process, with its exit codes and one-line errors."""

import json

import pytest

import mpeds


def test_a_verb_runs_and_its_lineage_records_the_given_args(workdir):
    args = ["generate", "--env", "spread", "--policy", "random", "--episodes", "4",
            "--seed", "2", "-o", "d"]
    assert mpeds.cli(args) == 0
    manifest = json.loads((workdir / "d" / "manifest.json").read_text())
    assert manifest["lineage"][-1]["args"] == args


def test_help_returns_zero(capfd):
    assert mpeds.cli(["--help"]) == 0
    assert "generate" in capfd.readouterr().out
    assert mpeds.cli(["filter", "--help"]) == 0
    assert "--ratio" in capfd.readouterr().out


def test_usage_error_is_one_line_and_exit_2(capfd):
    assert mpeds.cli(["generate", "--no-such-flag"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mpeds: error: ")


def test_verb_error_is_one_line_naming_the_file_and_exit_1(workdir, capfd):
    assert mpeds.cli(["inspect", "missing-dir"]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing-dir" in err[0]


def test_console_script_matches(workdir):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", "import mpeds; mpeds._console()", "env", "list", "--json"],
        capture_output=True, text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "spread" in done.stdout


def test_prey_does_not_leak_from_one_call_to_the_next(workdir, capfd):
    args = ["eval", "--env", "tag-paper", "--policy", "random", "--episodes", "1"]
    assert mpeds.cli([*args, "--prey", "elsewhere"]) == 1
    assert "elsewhere" in capfd.readouterr().err
    code = mpeds.cli(args)
    err = capfd.readouterr().err
    assert "elsewhere" not in err
    assert code == 0 or "tag-paper-prey" in err or "MPEDS_PREY" in err
    with pytest.raises(mpeds.Error, match="elsewhere"):
        mpeds.VecEnv("tag-paper", 1, prey="elsewhere")
    with pytest.raises(mpeds.Error) as raised:
        mpeds.VecEnv("tag-paper", 1)
    assert "elsewhere" not in str(raised.value)


def test_ctrl_c_stops_a_long_verb_and_writes_nothing(workdir):
    import signal
    import subprocess
    import sys

    script = (
        "import mpeds, sys\n"
        "print('started', flush=True)\n"
        "mpeds.cli(['vdn', 'train', '--env', 'spread', '--timesteps', '1000000000',\n"
        "           '--test-interval', '2000', '--test-episodes', '8', '-o', 'out'])\n"
        "print('finished', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=workdir,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "started"
    import time

    time.sleep(2.0)  # well inside the run: a billion env steps take hours
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("the verb did not stop on Ctrl-C")
    assert "KeyboardInterrupt" in err, err
    assert "finished" not in out
    assert "mpeds: interrupted: nothing was written" in err
    assert list(workdir.iterdir()) == [], "no output, no temporary directory left"


def test_the_console_script_ends_quietly_on_a_closed_pipe():
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # `mpeds env list | head -0`
    done = subprocess.run([sys.executable, "-c", "import mpeds; mpeds._console()", "env", "list"],
                          stdout=write, stderr=subprocess.PIPE, text=True)
    os.close(write)
    assert "panicked" not in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert done.returncode == -13
