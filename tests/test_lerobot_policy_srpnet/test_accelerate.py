"""lerobot-train under accelerate with two CPU processes (gloo), as a multi-GPU user runs it."""

import random
import re
import socket
import subprocess

import pytest
from conftest import BIN, TINY_SRPNET_FLAGS, lerobot_train, preprocessed_frames
from lerobot.datasets import LeRobotDataset
from lerobot_policy_srpnet import SRPNetPolicy

from ppg_lerobot.actions import Push

# name: (labelled dataset fixture, flags). DDP's own failure is a parameter without a gradient: the full
# network, and the one without its action branch and image inputs. The Dracaena's height head adds an
# output every step uses, and is trained in one process in test_srpnet.py.
VARIANTS = {
    "vines, full": ("labelled_vines", []),
    "vines, no action, no image": (
        "labelled_vines",
        ["--policy.use_action=false", "--policy.use_rgb=false", "--policy.use_height=false"],
    ),
}
TRAIN = ["--policy.type=srpnet", *TINY_SRPNET_FLAGS, "--policy.optimizer_lr=1e-3", "--seed=0"]


def free_port() -> int:
    """A free port below the kernel's ephemeral range (32768 and up here), which outgoing connections,
    gloo's own among them, take from: a port from there can be taken again before accelerate binds it,
    and the other rank then waits for a rendezvous that never comes."""
    for port in random.Random().sample(range(20000, 32000), 200):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("No free port in 20000-32000")


def accelerate_two_processes() -> tuple[str, ...]:
    """accelerate 1.16 has no --multi_cpu, and --cpu starts one process; --multi_gpu on a CPU-only host
    starts two processes that choose gloo."""
    return (
        str(BIN / "accelerate"),
        "launch",
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        f"--main_process_port={free_port()}",
    )


def losses(log: str) -> list[float]:
    return [float(v) for v in re.findall(r"step:\d+ .*? loss:([0-9.]+)", log)]


def train_in_two_processes(labelled, output, flags):
    """4 steps under accelerate with two gloo processes (25-40 s here), once. The hang the suite used to
    retry (about 2 launches in 5, LeRobot 0.6.1) did not come back in 12 launches on LeRobot 0.6.1 and
    0.7.1, at normal and at real-time priority, so there is no retry: a launch still running after 150 s
    fails with every rank's Python stack (faulthandler, on SIGABRT), to show where it waits."""
    launcher = accelerate_two_processes()
    try:
        return lerobot_train(
            labelled, output, *flags, steps=4, batch_size=2, launcher=launcher, timeout=150, stacks_on_timeout=True
        )
    except subprocess.TimeoutExpired as hung:
        raise AssertionError(f"accelerate with two gloo processes hung; the ranks' stacks:\n{hung.stderr}") from None


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_two_processes_train_srpnet_to_a_checkpoint_that_plans(request, tmp_path, variant):
    fixture, variant_flags = VARIANTS[variant]
    labelled = request.getfixturevalue(fixture)
    flags = [*TRAIN, *variant_flags]
    result = train_in_two_processes(labelled, tmp_path / "ddp", flags)
    log = result.stdout + result.stderr
    assert result.returncode == 0, log[-3000:]
    assert "Effective batch size: 2 x 2 dp workers x 1 grad accum = 4" in log  # batch per process x world size
    assert "SRPNet trains in process 0 of 2" in log
    policy = SRPNetPolicy.from_pretrained(tmp_path / "ddp" / "checkpoints" / "000004" / "pretrained_model")
    [frame] = preprocessed_frames(policy.config, LeRobotDataset("local/x", root=labelled), [0])
    push = policy.select_action(frame)
    assert policy.config.setup.action_space.is_feasible(Push.from_array(push[0].numpy()))
    if variant == "vines, full":  # the same total batch in one process learns alike
        single = lerobot_train(labelled, tmp_path / "one", *flags, steps=4, batch_size=4)
        assert single.returncode == 0, single.stderr[-3000:]
        assert "Effective batch size: 4 x 1 dp workers x 1 grad accum = 4" in single.stdout + single.stderr
        ddp, one = losses(log), losses(single.stdout + single.stderr)
        assert len(ddp) == len(one) == 4
        # Not step for step: each rank draws the same augmentations (same seed) for its half of the batch,
        # so the samples' flips and jitter differ from the single process's (LeRobot 0.7.1, 6 pushes).
        mean_gap = sum(abs(a - b) for a, b in zip(ddp, one, strict=True)) / len(one)
        assert mean_gap < 0.1 * one[0], (ddp, one)
