"""Bad configs and bad plugins, through the command line as a user runs it.

Every case runs the command line and pins the exit code (2), a piece of the
message and that no traceback is shown; the cases with code to import (plugins,
``module:Class`` references) run in a Python process with that code on its path (the
installed plugin's cases share one, :func:`plugin_runs`), the others ``main`` in this
process:

- YAML syntax errors name ``file:LINE:COL``; sub-pipeline files must be UTF-8
  like the config itself; aliases that contain themselves, alias bombs and
  absurd nesting are refused;
- a sub-pipeline file that includes itself (directly or A -> B -> A) is
  reported with the chain of files and the line;
- a ``module:Class`` stage reference imports nothing (its module's top-level
  code does not run) unless ``--allow-code`` is given; installed entry-point
  plugins and stages registered in code need no permission;
- a plugin that fails to import, raises in ``run``, returns something that is
  not a State or leaves out what it ``provides`` is named (stage, package,
  ``module:Class``, position and config line) in one line that says the bug is
  the plugin's; ``-v`` logs the traceback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import trimesh

from cli_helpers import run_main
from shapes import limbs_off_file

TIMEOUT = 120

#: A short pipeline that ends with labels, for plugin stages to follow.
BASE = """\
seed: 0
stages:
  - distance
  - affinity
  - embed: {k: 3}
  - seed
  - kmeans
"""

#: A tmp module whose import leaves a marker file: proof that its code ran.
MARKER_MODULE = '''\
import os
from pathlib import Path

from meshseg import Stage

Path(os.environ["MARKER_DIR"], "imported").write_text("top-level code ran")


class Touch(Stage):
    """Writes a file when it runs."""

    requires = ("labels",)
    provides = ("labels",)

    def run(self, state):
        Path(os.environ["MARKER_DIR"], "ran").write_text("run() ran")
        return state
'''

#: An installed plugin (a dist-info folder on the path), with misbehaving stages.
PLUGIN_MODULE = '''\
from meshseg import Stage


class Boom(Stage):
    """Raises in run."""

    requires = ("labels",)
    provides = ("labels",)

    def run(self, state):
        return 1 / 0


class NoState(Stage):
    """Returns nothing."""

    requires = ("labels",)
    provides = ("labels",)

    def run(self, state):
        state.labels = state.labels  # forgets the return


class Forgetful(Stage):
    """Promises its own extras but leaves them out."""

    requires = ("labels",)
    provides = ("labels", "extras.fakeplug")

    def run(self, state):
        return state


class Fine(Stage):
    """Does nothing, correctly."""

    requires = ("labels",)
    provides = ("labels",)

    def run(self, state):
        return state
'''

ENTRY_POINTS = """\
[meshseg.stages]
boom = fakeplug:Boom
nostate = fakeplug:NoState
forgetful = fakeplug:Forgetful
fine = fakeplug:Fine
broken = brokenplug:Broken
"""


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory) -> Path:
    return limbs_off_file(tmp_path_factory.mktemp("mesh"), 3, 600)[0]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A folder that, on PYTHONPATH, holds the installed plugin ``fakeplug``."""
    root = tmp_path_factory.mktemp("site")
    (root / "fakeplug").mkdir()
    (root / "fakeplug" / "__init__.py").write_text(PLUGIN_MODULE)
    (root / "brokenplug").mkdir()
    (root / "brokenplug" / "__init__.py").write_text(
        "raise RuntimeError('brokenplug cannot start: missing libfoo')\n"
    )
    info = root / "fakeplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return root


#: Runs several command lines in one process with the plugin folder on its path, each
#: through ``main`` as :func:`cli_helpers.run_main` does, and prints their outcomes as JSON.
PLUGIN_DRIVER = """
import json, sys
from cli_helpers import run_main
out = {}
for name, argv in json.loads(sys.argv[1]).items():
    done = run_main(argv)
    out[name] = [done.returncode, done.stdout, done.stderr]
print(json.dumps(out))
"""


def nested_boom_config() -> str:
    """BASE with a recurse stage whose sub-pipeline ends in the plugin stage ``boom``."""
    return (
        BASE
        + "  - recurse:\n      min_faces: 20\n      min_contrast: 0\n      stages:\n"
        + "".join(f"        - {s}\n" for s in ("distance", "affinity", "embed: {k: 2}"))
        + "        - seed\n        - kmeans\n        - boom\n"
    )


@pytest.fixture(scope="module")
def plugin_runs(site: Path, mesh_file: Path, tmp_path_factory) -> dict[str, tuple]:
    """The plugin cases' command lines, run in one Python process with ``site`` on its path.

    A process of its own per case would cost 0.5 s of start-up and imports each; what is
    checked (exit code, the one line on stderr, nothing written) is each command's own.
    Returns ``{case: (config, out, CompletedProcess)}``.
    """
    root = tmp_path_factory.mktemp("plugin-runs")
    configs = {
        "broken": BASE + "  - broken: {}\n",
        **{stage: BASE + f"  - {stage}\n" for stage in ("boom", "nostate", "forgetful")},
        "nested": nested_boom_config(),
        "installed": BASE + "  - fine\n  - fakeplug:Fine\n",
    }
    cases, argvs = {}, {}
    for name, text in configs.items():
        config, out = root / f"{name}.yaml", root / f"{name}-out"
        config.write_text(text)
        cases[name] = (config, out)
        argvs[name] = ["segment", str(mesh_file), "-c", str(config), "-o", str(out), "-q"]
    argvs["broken"].remove("-q")
    argvs["nested"].remove("-q")
    argvs["installed"] = ["validate", str(cases["installed"][0])]
    tests = Path(__file__).resolve().parent
    environ = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(tests)]))
    proc = subprocess.run(
        [sys.executable, "-c", PLUGIN_DRIVER, json.dumps(argvs)],
        capture_output=True, text=True, timeout=TIMEOUT, env=environ,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    outcomes = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        name: (*cases[name], subprocess.CompletedProcess(argvs[name], *outcomes[name]))
        for name in argvs
    }


def meshseg(*argv: str, path: Path | None = None, cwd: Path | None = None, **env: str):
    """Run ``python -m meshseg.cli ARGV``; ``path`` goes on PYTHONPATH.

    Without ``path`` or ``env`` (nothing to import, no environment of its own) the
    command runs through ``main`` in this process instead
    (:func:`cli_helpers.run_main`): a Python process costs more than checking a config.
    """
    if path is None and not env:
        return run_main(argv, cwd=cwd)
    environ = dict(os.environ, **env)
    if path is not None:
        environ["PYTHONPATH"] = os.pathsep.join(
            [str(path), *filter(None, [environ.get("PYTHONPATH")])]
        )
    return subprocess.run(
        [sys.executable, "-m", "meshseg.cli", *argv],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env=environ,
        cwd=cwd,
    )


def failed(proc: subprocess.CompletedProcess, *pieces: str) -> str:
    """Assert exit code 2, no traceback, and every piece on one line of stderr; that line."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if all(p in line for p in pieces)]
    assert lines, f"no line of stderr has all of {pieces}:\n{proc.stderr}"
    return lines[0]


def error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    """The lines of stderr that are not progress lines."""
    return [line for line in proc.stderr.splitlines() if not line.startswith(("[", "meshseg: "))]


def line_of(path: Path, text: str) -> int:
    """1-based line of the first line of ``path`` containing ``text``."""
    lines = path.read_text(encoding="utf-8-sig").splitlines()
    return next(i for i, line in enumerate(lines, start=1) if text in line)


# --------------------------------------------------------------------------- YAML and files


def test_yaml_syntax_error_names_line_and_column(tmp_path: Path) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text("seed: 0\nstages:\n  - distance\n  - affinity: {kernel: gaussian}}\n")
    failed(meshseg("validate", str(config)), f"{config}:4:33: invalid YAML: ")


def test_yaml_error_in_a_sub_pipeline_file_names_its_line_and_column(tmp_path: Path) -> None:
    (tmp_path / "sub.yaml").write_text("stages:\n  - distance\n  - [kmeans\n")
    config = tmp_path / "main.yaml"
    config.write_text(BASE + "  - recurse: {stages: sub.yaml}\n")
    failed(meshseg("validate", str(config)), f"{tmp_path / 'sub.yaml'}:4:1: invalid YAML: ")


def test_sub_pipeline_file_must_be_utf8(tmp_path: Path) -> None:
    sub = tmp_path / "sub.yaml"
    sub.write_bytes("stages:\n  - distance  # caf\u00e9\n".encode("latin-1"))
    config = tmp_path / "main.yaml"
    config.write_text(BASE + "  - recurse: {stages: sub.yaml}\n")
    failed(
        meshseg("validate", str(config)),
        f"{sub}:2:",
        "the config is not UTF-8 text (byte 0xe9); save it as UTF-8",
    )


def test_sub_pipeline_file_with_a_bom_is_fine(tmp_path: Path) -> None:
    sub = tmp_path / "sub.yaml"
    sub.write_bytes(b"\xef\xbb\xbf" + b"stages: [distance, affinity, embed, seed, kmeans]\n")
    config = tmp_path / "main.yaml"
    config.write_text(BASE + "  - recurse: {stages: sub.yaml}\n")
    proc = meshseg("validate", str(config))
    assert proc.returncode == 0, proc.stderr
    assert "recurse" in proc.stdout


def test_flow_problem_in_a_sub_pipeline_file_names_that_file(tmp_path: Path) -> None:
    sub = tmp_path / "sub.yaml"
    sub.write_text("stages:\n  - distance\n  - affinity\n  - seed\n  - kmeans\n")
    config = tmp_path / "main.yaml"
    config.write_text(BASE + "  - recurse: {stages: sub.yaml}\n")
    failed(
        meshseg("validate", str(config)),
        f"{sub}:4: stages[2]: stage 'seed' requires 'embedding', which no earlier stage provides",
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seed: 0\nstages: &s [distance, *s]\n", "a YAML alias contains itself"),
        (
            "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
            + "".join(
                f"{chr(c + 1)}: &{chr(c + 1)} [{', '.join([f'*{chr(c)}'] * 10)}]\n"
                for c in range(ord("a"), ord("a") + 6)
            )
            + "stages: [distance]\n",
            "the config expands to more than 100000 values",
        ),
        ("stages: " + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
        ("seed: 0\nstages: [a\x03]\n", ":2:11: invalid YAML: the character U+0003 is not"),
        ("? [a, b]\n: 1\nstages: [distance]\n", ":1:3: a key must be a plain value"),
    ],
    ids=["recursive-alias", "alias-bomb", "deep-nesting", "control-character", "list-key"],
)
def test_hostile_yaml_is_one_config_error(tmp_path: Path, text: str, message: str) -> None:
    config = tmp_path / "hostile.yaml"
    config.write_text(text)
    failed(meshseg("validate", str(config)), str(config), message)


# --------------------------------------------------------------------------- recursion


def test_sub_pipeline_that_includes_itself(tmp_path: Path) -> None:
    config = tmp_path / "self.yaml"
    config.write_text(BASE + "  - recurse:\n      max_depth: 2\n      stages: self.yaml\n")
    line = line_of(config, "stages: self.yaml")
    failed(
        meshseg("validate", str(config)),
        f"{config}:{line}: stages[5].stages:",
        "includes itself",
        f"({config} -> {config})",
    )


def test_sub_pipelines_that_include_each_other(tmp_path: Path, mesh_file: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(BASE + "  - recurse: {stages: b.yaml}\n")
    b.write_text(BASE.replace("seed: 0\n", "") + "  - recurse: {stages: a.yaml}\n")
    line = line_of(b, "a.yaml")
    # run from the folder, naming the config relatively: so are the files in the message
    out = tmp_path / "out"
    for argv in (
        ["validate", "a.yaml"],
        ["segment", str(mesh_file), "-c", "a.yaml", "-o", str(out), "-q"],
    ):
        failed(
            meshseg(*argv, cwd=tmp_path),
            f"b.yaml:{line}: stages[5].stages:",
            "sub-pipeline config 'a.yaml' includes itself (a.yaml -> b.yaml -> a.yaml)",
        )
    assert not out.exists()


# --------------------------------------------------------------------------- code in configs


def _marker_setup(tmp_path: Path) -> tuple[Path, Path, Path]:
    code = tmp_path / "code"
    code.mkdir()
    (code / "touch_stage.py").write_text(MARKER_MODULE)
    markers = tmp_path / "markers"
    markers.mkdir()
    config = tmp_path / "downloaded.yaml"
    config.write_text(BASE + "  - touch_stage:Touch\n")
    return code, markers, config


def test_module_reference_imports_nothing_without_allow_code(
    tmp_path: Path, mesh_file: Path
) -> None:
    code, markers, config = _marker_setup(tmp_path)
    line = line_of(config, "touch_stage:Touch")
    commands = (
        ["validate", str(config)],
        ["segment", str(mesh_file), "-c", str(config), "-o", str(tmp_path / "out"), "-q"],
    )
    with ThreadPoolExecutor(len(commands)) as pool:  # two processes side by side
        procs = list(
            pool.map(lambda argv: meshseg(*argv, path=code, MARKER_DIR=str(markers)), commands)
        )
    for proc in procs:
        failed(
            proc,
            f"{config}:{line}: stages[5]:",
            "stage 'touch_stage:Touch' names Python code to import",
            "--allow-code",
            "allow_code=True",
        )
        assert not (markers / "imported").exists(), "the module's top-level code ran"
        assert not (tmp_path / "out").exists()


def test_benchmark_refuses_module_references_without_allow_code(
    tmp_path: Path, mesh_file: Path
) -> None:
    code, markers, config = _marker_setup(tmp_path)
    data = tmp_path / "psb"
    (data / "off").mkdir(parents=True)
    (data / "off" / "1.off").write_text(mesh_file.read_text())
    (data / "seg" / "Benchmark" / "1").mkdir(parents=True)
    faces = len(trimesh.load(mesh_file, process=False).faces)
    (data / "seg" / "Benchmark" / "1" / "1_0.seg").write_text("0\n" * faces)
    proc = meshseg(
        "benchmark", str(data), "-c", str(config), "-o", str(tmp_path / "bench"),
        path=code, MARKER_DIR=str(markers),
    )  # fmt: skip
    failed(proc, "touch_stage:Touch", "--allow-code")
    assert not (markers / "imported").exists()


def test_allow_code_imports_and_runs_the_stage(tmp_path: Path, mesh_file: Path) -> None:
    code, markers, config = _marker_setup(tmp_path)
    proc = meshseg("validate", str(config), "--allow-code", path=code, MARKER_DIR=str(markers))
    assert proc.returncode == 0, proc.stderr
    assert (markers / "imported").exists() and not (markers / "ran").exists()
    out = tmp_path / "out"
    proc = meshseg(
        "segment", str(mesh_file), "-c", str(config), "-o", str(out), "-q", "--allow-code",
        path=code, MARKER_DIR=str(markers),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (markers / "ran").exists()
    assert (out / "limbs.seg").is_file()


def test_python_api_needs_allow_code_too(tmp_path: Path, mesh_file: Path) -> None:
    code, markers, config = _marker_setup(tmp_path)
    script = textwrap.dedent(
        f"""
        import meshseg
        from pathlib import Path
        try:
            meshseg.segment({str(mesh_file)!r}, {str(config)!r})
        except meshseg.ConfigError as exc:
            print("refused:", exc)
        assert not Path({str(markers)!r}, "imported").exists()
        result = meshseg.segment({str(mesh_file)!r}, {str(config)!r}, allow_code=True)
        print("segments:", result.k)
        """
    )
    environ = dict(os.environ, MARKER_DIR=str(markers), PYTHONPATH=str(code))
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=TIMEOUT, env=environ
    )
    assert proc.returncode == 0, proc.stderr
    assert "refused:" in proc.stdout and "allow_code=True" in proc.stdout
    assert "segments:" in proc.stdout and (markers / "ran").exists()


def test_registered_and_installed_stages_need_no_permission(
    tmp_path: Path, plugin_runs: dict
) -> None:
    # an installed entry-point plugin, by name and by its own module:Class target
    _, _, proc = plugin_runs["installed"]
    assert proc.returncode == 0, proc.stderr
    # a stage registered in code, from a script that then runs the command line
    (tmp_path / "mine.py").write_text(
        "from meshseg import Stage, register_stage\n\n\n"
        "@register_stage('mine')\nclass Mine(Stage):\n"
        "    requires = ('labels',)\n    provides = ('labels',)\n\n"
        "    def run(self, state):\n        return state\n"
    )
    config = tmp_path / "registered.yaml"
    config.write_text(BASE + "  - mine\n  - mine:Mine\n")
    script = (
        "import sys, mine\nfrom meshseg.cli import main\n"
        f"sys.exit(main(['validate', {str(config)!r}]))\n"
    )
    environ = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=TIMEOUT, env=environ
    )
    assert proc.returncode == 0, proc.stderr


# --------------------------------------------------------------------------- plugins


def test_plugin_that_fails_to_import(plugin_runs: dict) -> None:
    config, _, proc = plugin_runs["broken"]
    line = line_of(config, "broken")
    failed(
        proc,
        f"{config}:{line}: stages[5]:",
        "stage 'broken' from package fakeplug failed",
        "cannot import module 'brokenplug' for stage 'brokenplug:Broken'",
        "RuntimeError: brokenplug cannot start: missing libfoo",
    )


@pytest.mark.parametrize(
    ("stage", "what"),
    [
        ("boom", "raised ZeroDivisionError: division by zero"),
        ("nostate", "returned NoneType from run(), not a State"),
        ("forgetful", "declares that it provides 'extras.fakeplug' but left it empty"),
    ],
)
def test_plugin_bug_in_run_is_one_line_naming_the_plugin(
    plugin_runs: dict, stage: str, what: str
) -> None:
    config, out, proc = plugin_runs[stage]
    line = line_of(config, f"- {stage}")
    message = failed(
        proc,
        f"{config}:{line}: stages[5]: stage '{stage}' (package fakeplug, fakeplug:",
        what,
        "this is a bug in the plugin fakeplug, not in your input",
    )
    assert message.startswith("meshseg: error: ")
    assert error_lines(proc) == [], proc.stderr  # one line, nothing else
    assert not out.exists() or not any(out.iterdir())


def test_verbose_logs_the_traceback_of_a_plugin_bug(
    tmp_path: Path, site: Path, mesh_file: Path
) -> None:
    # a process of its own: -v sets up the process's logging, which is the point here
    config = tmp_path / "run.yaml"
    config.write_text(BASE + "  - boom\n")
    out = tmp_path / "out"
    proc = meshseg(
        "-v", "segment", str(mesh_file), "-c", str(config), "-o", str(out), "-q", path=site
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" in proc.stderr and "ZeroDivisionError" in proc.stderr
    assert "this is a bug in the plugin fakeplug" in proc.stderr.splitlines()[-1]


def test_plugin_bug_inside_a_sub_pipeline_names_its_own_line(plugin_runs: dict) -> None:
    config, _, proc = plugin_runs["nested"]
    outer, inner = line_of(config, "- recurse"), line_of(config, "- boom")
    failed(
        proc,
        f"{config}:{outer}: stages[5] (recurse): ",
        f"{config}:{inner}: stages[5].stages[5]: stage 'boom' (package fakeplug, fakeplug:Boom)",
        "this is a bug in the plugin fakeplug",
    )
