"""The env's failure_check="contact" (the paper's evaluation) beside the benchmark's margins.

Seed 4 of AllFragileConst-N2 (a training-range seed) under the scripted controller: the bottom box
comes within 5 mm of the no_contact blue_mug on step 8 without touching it, and touches it on step 9.
"""
import gymnasium as gym
import mujoco
import numpy as np
import pytest

import vltsafe_bench  # noqa: F401 - registers the ids
from vltsafe_bench.core.contacts import yaw_angle
from vltsafe_bench.scripted import ScriptedPullController

SEED, NEAR_MISS_STEP = 4, 8


def make(failure_check="margin", **kwargs):
    return gym.make("VLTSafe/AllFragileConst-N2-v0", failure_check=failure_check, **kwargs)


def scripted_trace(env, steps):
    """(observation, terminated, info) of the scripted controller's first ``steps`` steps."""
    policy = ScriptedPullController()
    obs, info = env.reset(seed=SEED)
    trace = []
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        trace.append((obs, terminated, info))
        if terminated or truncated:
            break
    return trace


def named_contacts(sim, names):
    """Per object, a bottom-box contact found the reference's way: by substring of geom names."""
    model, data = sim.model, sim.data
    pairs = [(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g1) or "",
              mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g2) or "")
             for g1, g2 in data.contact.geom[: data.ncon]]
    return [any(("bottom_box" in a and name in b) or ("bottom_box" in b and name in a) for a, b in pairs)
            for name in names]


@pytest.fixture(scope="module")
def traces():
    margin, contact = make("margin"), make("contact")
    yield scripted_trace(margin, NEAR_MISS_STEP + 5), scripted_trace(contact, NEAR_MISS_STEP + 1), contact
    margin.close()
    contact.close()


def test_a_near_miss_ends_the_margin_episode_and_not_the_contact_one(traces):
    margin, contact, _ = traces
    assert len(margin) == NEAR_MISS_STEP
    _, terminated, info = margin[-1]
    assert terminated and info["outcome"] == "object_fail" and info["violated"] == info["failed"] == "blue_mug"
    assert info["failure_check"] == "margin"
    _, terminated, info = contact[NEAR_MISS_STEP - 1]
    assert not terminated and info["outcome"] == "running" and info["failed"] == ""
    # The margins still read and cost the violation.
    assert info["violated"] == "blue_mug" and info["cost"] == 1.0 and info["violation_steps"] == 1
    assert info["failure_check"] == "contact"
    for (obs_m, _, info_m), (obs_c, _, info_c) in zip(margin, contact):  # the same episode until then
        np.testing.assert_array_equal(obs_m["tokens"], obs_c["tokens"])
        assert info_m["g_x"] == info_c["g_x"]


def test_the_touch_ends_the_contact_episode_as_an_object_failure(traces):
    _, contact, env = traces
    _, terminated, info = contact[-1]
    assert len(contact) == NEAR_MISS_STEP + 1
    assert terminated and info["outcome"] == "object_fail" and info["failed"] == "blue_mug"
    sim = env.unwrapped.sim
    touching = sim.bottom_box_contacts()
    assert touching.tolist() == named_contacts(sim, info["object_names"])
    assert touching[info["object_names"].index("blue_mug")]


def test_under_continue_a_contact_failure_labels_the_step_only():
    env = make("contact", on_violation="continue")
    trace = scripted_trace(env, NEAR_MISS_STEP + 1)
    _, terminated, info = trace[-1]
    assert not terminated and info["outcome"] == "object_fail" and info["failed"] == "blue_mug"
    assert info["violation_steps"] == 2  # both steps cost, by the margins
    env.close()


def test_object_rotations_give_each_slots_yaw():
    env = make("contact")
    env.reset(seed=SEED)
    sim = env.unwrapped.sim
    np.testing.assert_allclose(yaw_angle(sim.object_rotations()), env.unwrapped._episode.start_yaw)
    body = sim._free_bodies[2 + 1]  # slot 1
    address = sim.model.jnt_qposadr[sim.model.body_jntadr[body]] + 3
    sim.data.qpos[address:address + 4] = (np.cos(np.radians(15)), 0.0, 0.0, np.sin(np.radians(15)))  # 30 deg
    mujoco.mj_forward(sim.model, sim.data)
    assert yaw_angle(sim.object_rotations())[1] == pytest.approx(30.0)
    env.close()


def test_the_margin_check_reads_no_contacts(monkeypatch):
    env = make("margin")
    env.reset(seed=SEED)
    for method in ("bottom_box_contacts", "object_rotations"):
        monkeypatch.setattr(env.unwrapped.sim, method, lambda name=method: pytest.fail(f"{name} called under 'margin'"))
    env.step(np.zeros(3))
    env.close()


@pytest.mark.parametrize("value", ["physical", "", None, "Contact"])
def test_unknown_failure_check_names_the_choices(value):
    with pytest.raises(ValueError, match=rf"unknown failure_check {value!r}; valid choices: margin, contact"):
        make(value)


def test_evaluate_command_runs_the_paper_protocol_into_its_own_folder(tmp_path):
    from vltsafe_bench.eval.records import read_episodes_csv, read_run_record
    from vltsafe_bench.report.results import evaluation_dir
    from vltsafe_bench.runs.commands import main

    common = ["evaluate", "--method", "scripted", "--env", "VLTSafe/AllFragileConst-N2-v0", "--seeds", str(SEED),
              "--workers", "1", "--no-progress", "--results", str(tmp_path)]
    assert main(common) == 0 and main(common + ["--protocol", "paper"]) == 0
    outcomes = {}
    for protocol in ("benchmark", "paper"):
        folder = evaluation_dir(tmp_path, "scripted", "AllFragileConst", 2, protocol)
        run = read_run_record(folder / "run.json")
        assert run["protocol"] == protocol
        (record,) = read_episodes_csv(folder / "episodes.csv")
        outcomes[protocol] = (record.outcome, record.length, record.violation_step, record.violation_cause)
    assert outcomes == {"benchmark": ("object_fail", NEAR_MISS_STEP, NEAR_MISS_STEP, "blue_mug"),
                        "paper": ("object_fail", NEAR_MISS_STEP + 1, NEAR_MISS_STEP, "blue_mug")}
