"""Outputs, overwrite, scripts and hints: every verb the same (issue 28, items 1, 2, 3 and 8).

Every verb that writes checks each output before it starts (extension, parent folder, an existing
output, an input named as output) with :func:`linbtf.cli._common.check_output`. That the check comes
*first* is shown by giving a missing or unreadable input as well: the refusal must name the output;
the negative control, the same command with a good output, names the input.
"""

import argparse
import json
import subprocess
import sys

import pytest

import linbtf
from linbtf.cli import all_parsers, build_parser, main
from linbtf.cli._common import check_output
from linbtf.errors import ArgumentError


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def files(tmp_path_factory, small_sampling):
    d = tmp_path_factory.mktemp("outputs")
    btf = linbtf.synth.material("wood", 5, sampling=small_sampling, rng=1)
    linbtf.io.write(d / "w.npz", btf)
    model = linbtf.fit(btf, 3)
    linbtf.io.write(d / "m.npz", model)
    linbtf.io.write(d / "b.npz", linbtf.basis.train([model], 2))
    (d / "empty").mkdir()
    return d


#: Each verb that writes a file: its command line with {IN} (a missing input) and {OUT}, and a bad extension.
FILE_VERBS = {
    "synth": (["synth", "wood", "--size", "4", "-o", "{OUT}"], "x.png"),
    "fit": (["fit", "{IN}", "--rank", "2", "-o", "{OUT}"], "x.png"),
    "sampling": (["sampling", "{IN}", "-o", "{OUT}"], "x.npz"),
    "convert": (["convert", "{IN}", "{OUT}"], "x.png"),
    "import": (["import", "{EMPTY}", "-o", "{OUT}"], "x.btf"),
    "export": (["export", "{IN}", "-o", "{OUT}"], "x.jpg"),
    "basis train": (["basis", "train", "{IN}", "--basis-size", "2", "-o", "{OUT}"], "x.btf"),
    "basis project": (["basis", "project", "{IN}", "--basis", "{IN}", "-o", "{OUT}"], "x.png"),
    "multiplex pattern": None,  # any name is a text file: no extension to refuse
    "multiplex simulate": (["multiplex", "simulate", "{IN}", "-o", "{OUT}"], "x.zarr"),
    "multiplex demux": (["multiplex", "demux", "{IN}", "-o", "{OUT}"], "x.zarr"),
    "sparse plan": (["sparse", "plan", "--basis", "{IN}", "--budget", "3", "-o", "{OUT}"], "x.npz"),
    "sparse reconstruct": (
        ["sparse", "reconstruct", "--plan", "{IN}", "--basis", "{IN}", "--measured", "{IN}", "-o", "{OUT}"],
        "x.json",
    ),
    "render": (["render", "{IN}", "-o", "{OUT}"], "x.jpg"),
}
#: Each verb that writes a folder.
FOLDER_VERBS = {
    "compare": ["compare", "{IN}", "{IN}", "-o", "{OUT}"],
    "view": ["view", "{IN}", "--out", "{OUT}"],
    "demo": ["demo", "--out", "{OUT}"],
    "experiment sparse": ["experiment", "sparse", "--out", "{OUT}"],
}


def _argv(template, files, out):
    names = {"IN": files / "missing.npz", "EMPTY": files / "empty", "OUT": out}
    return [a.format(**names) for a in template]


@pytest.fixture
def no_work(monkeypatch):
    """Verbs without an input to be missing: their work fails loudly (status 1) if it is ever reached."""

    def reached(*args, **kwargs):
        raise AssertionError("the work started before the output was checked")

    from linbtf import demo
    from linbtf.experiments import sparse

    monkeypatch.setattr(linbtf.synth, "material", reached)
    monkeypatch.setattr(demo, "run_demo", reached)
    monkeypatch.setattr(sparse, "run", reached)


@pytest.mark.parametrize("verb", [v for v, t in FILE_VERBS.items() if t])
def test_a_file_output_is_checked_before_the_work(verb, files, tmp_path, capsys, no_work):
    template, bad = FILE_VERBS[verb]
    existing = tmp_path / ("e" + _good_suffix(verb))
    existing.write_bytes(b"kept")
    cases = [
        (tmp_path / bad, "is written as"),
        (tmp_path / "no" / "such" / ("x" + _good_suffix(verb)), "no such folder"),
        (existing, "exists (--force replaces it)"),
    ]
    for out, words in cases:
        code, _, err = _run(capsys, _argv(template, files, out))
        assert code == 2 and words in err and str(out) in err, (verb, out, err)
        assert err.count("\n") == 1 and "Traceback" not in err
    assert existing.read_bytes() == b"kept" and not (tmp_path / "no").exists()  # nothing made, nothing replaced
    # Negative control: a good output, and the refusal is the input's (or, without one, the work's).
    code, _, err = _run(capsys, _argv(template, files, tmp_path / ("fine" + _good_suffix(verb))))
    assert code in (1, 2) and "fine" not in err, (verb, err)


def _good_suffix(verb):
    return {"sampling": ".json", "export": ".png", "sparse plan": ".json", "render": ".png"}.get(verb, ".npz")


@pytest.mark.parametrize("verb", sorted(FOLDER_VERBS))
def test_a_folder_output_is_checked_before_the_work(verb, files, tmp_path, capsys, no_work):
    template = FOLDER_VERBS[verb]
    (tmp_path / "exists").mkdir()
    (tmp_path / "a-file").write_bytes(b"kept")
    for out, words in [
        (tmp_path / "exists", "exists (--force writes into it)"),
        (tmp_path / "a-file", "is a file"),
        (tmp_path / "no" / "maps", "no such folder"),
    ]:
        code, _, err = _run(capsys, _argv(template, files, out))
        assert code == 2 and words in err, (verb, out, err)
    code, _, err = _run(capsys, _argv(template, files, tmp_path / "a-file") + ["--force"])
    assert code == 2 and "is a file" in err  # --force never puts a folder where a file is
    assert not (tmp_path / "no").exists()


def test_force_replaces_and_an_input_is_never_the_output(files, tmp_path, capsys):
    w = files / "w.npz"
    out = tmp_path / "m.npz"
    out.write_bytes(b"old")
    assert _run(capsys, ["fit", w, "--rank", "2", "-o", out, "-q"])[0] == 2
    assert out.read_bytes() == b"old"
    code, stdout, _ = _run(capsys, ["fit", w, "--rank", "2", "-o", out, "-q", "--force"])
    assert code == 0 and f"wrote {out}" in stdout
    assert isinstance(linbtf.io.read(out), linbtf.LinearModel)
    code, _, err = _run(capsys, ["convert", w, w, "--force"])
    assert code == 2 and "is also an input" in err
    # compare -o into an existing folder with --force; the maps are written there
    (tmp_path / "maps").mkdir()
    code, _, err = _run(capsys, ["compare", w, files / "m.npz", "-o", tmp_path / "maps", "--force", "-q"])
    assert code == 0 and err == "" and any((tmp_path / "maps").iterdir())


def test_fit_output_in_lines_and_json(files, tmp_path, capsys):
    out = tmp_path / "m.npz"
    code, stdout, _ = _run(capsys, ["fit", files / "w.npz", "--rank", "2", "-o", out, "--json", "-q"])
    assert code == 0 and json.loads(stdout)["output"] == str(out)
    code, stdout, _ = _run(capsys, ["fit", files / "w.npz", "--rank", "2", "--json", "-q"])
    assert json.loads(stdout)["output"] is None


def test_check_output_directly(tmp_path):
    assert check_output(tmp_path / "a.npz", what="a model", suffixes=(".npz",)) == tmp_path / "a.npz"
    with pytest.raises(ArgumentError, match=r"^-o .*b\.png: a model is written as \.npz, \.zarr or \.btf$"):
        check_output(tmp_path / "b.png", what="a model", suffixes=(".npz", ".zarr", ".btf"))
    (tmp_path / "s.zarr").mkdir()  # a store is a folder: replaced with --force, refused without
    assert check_output(tmp_path / "s.zarr", what="a BTF", suffixes=(".zarr",), force=True)
    with pytest.raises(ArgumentError, match="exists"):
        check_output(tmp_path / "s.zarr", what="a BTF", suffixes=(".zarr",))
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(ArgumentError, match="is a folder"):
        check_output(tmp_path / "d.npz", what="a model", suffixes=(".npz",), force=True)
    (tmp_path / "f").write_text("")
    with pytest.raises(ArgumentError, match="is not a folder"):
        check_output(tmp_path / "f" / "x.npz", what="a model")


# -- scripts: -q, --json, --force and help on every verb -------------------------------------------


def _leaves():
    for p in all_parsers(build_parser()):
        if not any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
            yield p


def options_without_help(parser) -> list[str]:
    """The options and arguments of ``parser`` whose help is empty (hidden, renamed ones aside)."""
    return [
        a.option_strings[0] if a.option_strings else a.dest
        for a in parser._actions
        if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
        and a.help != argparse.SUPPRESS
        and not (a.help or "").strip()
    ]


def test_every_option_has_help():
    missing = {p.prog: options_without_help(p) for p in all_parsers(build_parser())}
    assert not {k: v for k, v in missing.items() if v}
    # Negative control: the check finds an option without help.
    fake = argparse.ArgumentParser(prog="fake")
    fake.add_argument("--seed", type=int, default=0)
    fake.add_argument("file", help="  ")
    assert options_without_help(fake) == ["--seed", "file"]


def test_every_verb_takes_q_and_json_and_every_writer_force():
    leaves = list(_leaves())
    assert len(leaves) > 20
    for p in leaves:
        names = {o for a in p._actions for o in a.option_strings}
        assert {"-q", "--json"} <= names, p.prog
        writes = any(a.dest in ("output", "out") for a in p._actions)
        if writes and p.prog != "linbtf experiment open-questions":  # resumes in its folder: accepted as it is
            assert "--force" in names, p.prog
    help_text = build_parser()._subparsers._group_actions[0].choices["fit"].format_help()
    assert "an existing output is refused" in " ".join(help_text.split())  # the rule, in each verb's --help


def test_view_prints_lines_and_json_on_request(files, tmp_path, capsys):
    code, out, _ = _run(capsys, ["view", files / "m.npz", "--out", tmp_path / "v", "-q"])
    assert code == 0 and out.startswith("wrote ") and "{" not in out
    code, out, err = _run(capsys, ["view", files / "m.npz", "--out", tmp_path / "v", "--json", "--force"])
    assert code == 0 and json.loads(out)["output"] == str(tmp_path / "v")


def test_demo_json(monkeypatch, tmp_path, capsys):
    from linbtf import demo

    monkeypatch.setattr(demo, "run_demo", lambda out, **kw: {"materials": [1, 2], "wall_seconds": 0.5})
    code, out, _ = _run(capsys, ["demo", "--out", tmp_path / "d", "--json", "-q"])
    assert code == 0 and json.loads(out)["materials"] == 2


# -- hints that lead on ------------------------------------------------------------------------------


def test_hints(files, tmp_path, capsys):
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "light_directions.txt").write_text("0 0 1\n0.3 0 0.9\n")
    code, _, err = _run(capsys, ["fit", photos, "--rank", "2"])
    assert code == 2 and "a folder of photographs" in err and f"linbtf import {photos}" in err
    code, _, err = _run(capsys, ["fit", files / "empty", "--rank", "2"])  # negative control: not photographs
    assert code == 2 and "linbtf import" not in err
    code, _, err = _run(capsys, ["fit", files / "m.npz", "--rank", "2"])
    assert code == 2 and "a model already" in err
    code, _, err = _run(capsys, ["import", tmp_path / "nowhere", "-o", tmp_path / "x.npz"])
    assert code == 2 and "no such folder" in err
    code, _, err = _run(capsys, ["import", files / "w.npz", "-o", tmp_path / "x.npz"])
    assert code == 2 and "a file, not a folder" in err


def test_hint_on_the_real_rti_folder(capsys):
    from pathlib import Path

    lion = Path("/work/shared/data/rti-lion")
    if not (lion / "dirs.lp").is_file():
        pytest.skip("the rti-lion capture is not on this machine")
    code, _, err = _run(capsys, ["fit", lion, "--rank", "8"])
    assert code == 2 and "linbtf import" in err and "rti-lion.npz" in err


def test_subprocess_exit_status(files, tmp_path):
    """The real entry point: one line, status 2."""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "linbtf.cli",
            "fit",
            str(files / "w.npz"),
            "--rank",
            "2",
            "-o",
            str(tmp_path / "out.png"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        r.returncode == 2
        and r.stderr == f"linbtf fit: error: -o {tmp_path / 'out.png'}: a model is written as .npz, .zarr or .btf\n"
    )
