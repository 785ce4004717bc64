"""Outputs that cannot be written are refused before any work, by every command, naming the
option and the user's path (not a temporary file): an existing file where a folder is
expected, a device, a read-only folder, a full disk, a missing folder.

Read-only folders and full disks are real: small tmpfs mounts (root ignores permission bits,
so a chmod proves nothing); without the right to mount, those cases are skipped.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from pfva_dyn._atomic import atomic_write, check_writable
from pfva_dyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf" / "planar3r.urdf"
RUN = Path("run.csv")   # written by _run_file


def _mount(path: Path, *options: str) -> Path:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join(("size=64k", *options)),
                        "tmpfs", str(path)], capture_output=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    return path


@pytest.fixture()
def read_only(tmp_path):
    p = _mount(tmp_path / "ro", "ro")
    yield p
    subprocess.run(["umount", str(p)])


@pytest.fixture()
def full(tmp_path):
    p = _mount(tmp_path / "full")
    try:
        with open(p / "filler", "wb") as fh:
            fh.write(bytes(64 * 1024))
    except OSError:
        pass
    yield p
    subprocess.run(["umount", str(p)])


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return rc, cap.out, cap.err


# every command's output option, with the kind of output it takes
COMMANDS = [
    ("demo", lambda out: ["demo", "--out", out, "--no-plots"], "--out", "dir"),
    ("bench", lambda out: ["bench", "--quick", "--out", out], "--out", "dir"),
    ("spec", lambda out: ["spec", "--urdf", URDF, "--to-urdf", out], "--to-urdf", "file"),
    ("spec toml", lambda out: ["spec", "--urdf", URDF, "--to-toml", out], "--to-toml", "file"),
    ("view", lambda out: ["view", "--robot", "arm3r", "--html", out], "--html", "file"),
    ("study", lambda out: ["study", "rsf", "--robot", "arm3r", "--task", "finishing",
                           "--values", "10", "20", "--out", out], "--out", "dir"),
    ("diagnose", lambda out: ["diagnose", "--robot", "arm3r", "--data", RUN, "--json", out],
     "--json", "file"),
]


@pytest.fixture(scope="module", autouse=True)
def _run_file(tmp_path_factory):
    """A small measured run for ``pfva diagnose`` (written once)."""
    from pfva_dyn.diagnose import generate
    from pfva_dyn.measure import write_measurement
    from pfva_dyn.model import arm3r

    global RUN
    RUN = tmp_path_factory.mktemp("run") / "run.csv"
    m, _ = generate(arm3r.robot(case=3), duration=1.0, dt=2e-3, seed=1)
    write_measurement(m, RUN)


@pytest.mark.parametrize("name, argv, opt, kind", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_read_only_folder_refused_before_work(name, argv, opt, kind, read_only, capsys):
    out = read_only / ("x" if kind == "dir" else "x.out")
    rc, stdout, err = _cli(capsys, *argv(out))
    assert rc == 2
    assert f"error: {opt} '{out}'" in err and "read-only file system" in err
    assert ".tmp" not in err and stdout == ""     # nothing was done, nothing printed


@pytest.mark.parametrize("name, argv, opt, kind", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_full_disk_refused_before_work(name, argv, opt, kind, full, capsys):
    out = full / ("sub" if kind == "dir" else "x.out")
    rc, stdout, err = _cli(capsys, *argv(out))
    assert rc == 2
    assert f"error: {opt} '{out}'" in err and "full disk" in err
    assert stdout == ""


@pytest.mark.parametrize("name, argv, opt, kind", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_wrong_kind_of_path_refused(name, argv, opt, kind, tmp_path, capsys):
    if kind == "dir":      # an existing file where a folder is expected
        out = tmp_path / "a-file"
        out.write_text("x")
        expected = "exists and is not a folder"
    else:                  # a folder where a file is expected
        out = tmp_path
        expected = "is a folder; expected a file name"
    rc, _, err = _cli(capsys, *argv(out))
    assert rc == 2 and f"{opt} '{out}'" in err and expected in err


def test_a_device_is_not_an_output_file(capsys):
    rc, _, err = _cli(capsys, "spec", "--urdf", URDF, "--to-urdf", "/dev/full")
    assert rc == 2
    assert "--to-urdf '/dev/full' exists and is not a regular file" in err


def test_atomic_write_names_the_users_path(read_only, full):
    for folder, why in ((read_only, "read-only file system"), (full, "full disk")):
        target = folder / "result.json"
        with pytest.raises(OSError, match=rf"cannot write '{target}': its folder is on a "
                                          rf"{why}"):
            atomic_write(target, "x" * 100_000)
        assert [p.name for p in folder.iterdir() if p.name != "filler"] == []   # no temporary


def test_check_writable_probes_a_folder_to_be_made(read_only):
    with pytest.raises(OSError, match=rf"--out '{read_only}/a/b': '{read_only}', where it "
                                      "would be made, is on a read-only file system"):
        check_writable(read_only / "a" / "b", what="--out", directory=True)


def test_library_writers_name_the_users_path(read_only, full):
    from pfva_dyn.model import arm3r
    from pfva_dyn.simulate import simulate
    from pfva_dyn.view import export_html

    rob = arm3r.robot(case=3)
    res = simulate(rob, None, 0.02, dt=1e-3)
    for target in (read_only / "run.csv", full / "run.parquet", read_only / "run.png"):
        writer = res.plot if target.suffix == ".png" else res.save
        with pytest.raises(OSError, match=rf"cannot write '{target}'"):
            writer(target)
    with pytest.raises(OSError, match=rf"export_html path '{read_only}/scene.html'"):
        export_html(rob, res, read_only / "scene.html")


def test_missing_folder_is_named(tmp_path):
    target = tmp_path / "no" / "such" / "run.csv"
    with pytest.raises(FileNotFoundError, match=rf"cannot write '{target}': its folder "
                                                "does not exist"):
        atomic_write(target, "x")


@pytest.mark.parametrize("where", ["read_only", "full"])
def test_scratch_folder_checked_before_any_work(where, request, capsys):
    """``--spill always --scratch FULL``: a message before reading the run, not a
    traceback after it."""
    folder = request.getfixturevalue(where)
    rc, out, err = _cli(capsys, "diagnose", "--robot", "arm3r", "--data", RUN, "--spill",
                        "always", "--scratch", folder)
    assert rc == 2 and out == ""
    assert f"error: --scratch '{folder}' is on a " \
           f"{'read-only file system' if where == 'read_only' else 'full disk'}" in err


@pytest.mark.parametrize("opt", ["--to-toml", "--to-urdf"])
def test_spec_makes_the_folder_of_its_output(opt, tmp_path, capsys):
    """As diagnose --json and view --html do: a new folder is made, not an error after the
    work."""
    out = tmp_path / "new" / "deeper" / "robot.out"
    rc, stdout, _ = _cli(capsys, "spec", "--urdf", URDF, opt, out)
    assert rc == 0 and out.is_file() and f"wrote {out}" in stdout
