"""Every command in the docs runs as written: each fenced bash command of the README, docs/ and the other
guides names a real entry point (a console script, a script file, a make target), and every flag it
passes is one that command's --help lists, with the plugin types the command selects."""

import re
import shlex
from collections import defaultdict
from pathlib import Path

import pytest
from conftest import BIN, PROJECT, run_commands_concurrently

PAGES = [
    PROJECT / "README.md",
    PROJECT / "CONTRIBUTING.md",
    *sorted((PROJECT / "docs").glob("*.md")),
    PROJECT / "policies" / "lerobot_policy_srpnet" / "pretrained" / "README.md",
]
SHELL = {"cd", "source", "wait", "export", "mkdir", "cp", "kill", "rerun", "trackio", "git", "pip", "sudo", "ls"}
SEPARATORS = {"&&", "||", ";", "&", "|"}
CHOICE = re.compile(r"--[\w.]*type=|--policy\.path=")
READ_BEFORE_DRACCUS = {"--help", "--policy.path"}  # LeRobot's parser takes these itself; --help may not list them


def fenced_commands(page: Path) -> list[str]:
    """The shell commands of a page's ```bash blocks: continuation lines joined, comments dropped."""
    commands = []
    for block in re.findall(r"^ *```bash\n(.*?)^ *```", page.read_text(), re.S | re.M):
        joined = re.sub(r"\\\n\s*", " ", block)
        commands += [line.strip() for line in joined.splitlines() if line.strip() and not line.strip().startswith("#")]
    return commands


def without_substitutions(command: str) -> str:
    """``$(which X)`` as X; any other ``$( ... )`` as one placeholder word."""
    command = re.sub(r"\$\(which ([\w-]+)\)", r"\1", command)
    out, depth = [], 0
    i = 0
    while i < len(command):
        if command.startswith("$(", i):
            depth += 1
            if depth == 1:
                out.append("SUBSTITUTED")
            i += 2
            continue
        if depth and command[i] == "(":
            depth += 1
        elif depth and command[i] == ")":
            depth -= 1
        elif not depth:
            out.append(command[i])
        i += 1
    return "".join(out)


def simple_commands(command: str) -> list[list[str]]:
    """A command line's simple commands, as argv, without leading VAR=value assignments."""
    lexer = shlex.shlex(without_substitutions(command), posix=True, punctuation_chars=";&|")
    lexer.whitespace_split, lexer.commenters = True, "#"
    argvs, argv = [], []
    for token in lexer:
        if token in SEPARATORS:
            argvs.append(argv)
            argv = []
        else:
            argv.append(token)
    argvs.append(argv)
    return [a[next(i for i, t in enumerate(a) if not re.fullmatch(r"[A-Z_]+=\S*", t)) :] for a in argvs if a]


def entry_point(argv: list[str]) -> tuple[tuple[str, ...], list[str]] | None:
    """The command whose --help lists the flags (with the plugin types chosen), and the flags; None for
    a command checked otherwise (a make target, a shell script, a shell builtin)."""
    program, *args = argv
    program = program.removeprefix(".venv/bin/")
    if program == "accelerate" and args[:1] == ["launch"]:
        at = next(i for i, a in enumerate(args) if (BIN / a).exists() and a != "accelerate")
        return entry_point(args[at:])
    if program in ("python", "python3"):
        if args[:2] == ["-m", "pytest"] or args[:1] == ["-c"]:
            return None
        script = PROJECT / args[0]
        assert script.is_file(), f"{args[0]} does not exist"
        return ("python", str(script)), args[1:]
    if program == "make":
        targets = re.findall(r"^([\w-]+):", (PROJECT / "Makefile").read_text(), re.M)
        assert set(args) <= set(targets), f"make {args}: the Makefile has {targets}"
        return None
    if program.endswith(".sh"):
        assert (PROJECT / program).is_file(), f"{program} does not exist"
        return None
    if program in SHELL:
        return None
    assert (BIN / program).exists(), f"{program} is not an installed command"
    choices = [
        a.replace("--policy.path=" + a.split("=", 1)[-1], "--policy.type=srpnet") for a in args if CHOICE.match(a)
    ]
    return (program, *choices), args


def documented() -> tuple[dict[tuple[str, ...], list[tuple[str, str]]], list[str]]:
    """(command and chosen types) -> (page, flag) for every flag the docs pass; and every command that
    names no real entry point, with its page."""
    flags, problems = defaultdict(list), []  # a command without flags still has to print its help
    for page in PAGES:
        for line in fenced_commands(page):
            for argv in simple_commands(line):
                try:
                    found = entry_point(argv)
                except AssertionError as err:
                    problems.append(f"{page.relative_to(PROJECT)}: {err}")
                    continue
                if found:
                    key, args = found
                    flags[key] += [(page.name, a.split("=", 1)[0]) for a in args if a.startswith("--")]
    return dict(flags), problems


DOCUMENTED, PROBLEMS = documented()


def test_every_documented_command_names_a_real_entry_point():
    assert not PROBLEMS, "\n".join(PROBLEMS)


@pytest.fixture(scope="module")
def helps() -> dict:
    return run_commands_concurrently({key: (*key, "--help") for key in DOCUMENTED}, timeout=600)


def test_the_docs_hold_the_commands_a_user_needs():
    programs = {key[0] for key in DOCUMENTED}
    assert {"lerobot-record", "ppg-label", "lerobot-train", "lerobot-eval", "lerobot-rollout"} <= programs
    assert {"ppg-benchmark", "ppg-regenerate-datasets", "ppg-table1-campaign", "ppg-franka-check-reach"} <= programs


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(DOCUMENTED), ids=lambda key: " ".join(Path(k).name for k in key))
def test_every_documented_flag_is_one_the_command_takes(key, helps):
    result = helps[key]
    assert result.returncode == 0, result.stderr[-2000:]
    known = set(re.findall(r"--[\w.\-]+", result.stdout)) | READ_BEFORE_DRACCUS
    unknown = sorted({(page, flag) for page, flag in DOCUMENTED[key] if flag not in known})
    assert not unknown, f"{' '.join(key)}: its --help lists no {unknown}"


def test_every_relative_link_in_the_docs_leads_to_a_file():
    broken = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", page.read_text()):
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(PROJECT)}: {target}")
    assert not broken, broken
