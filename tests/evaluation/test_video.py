"""Films of episodes: captions, frame size and delays, the follow camera."""

import gymnasium as gym
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.evaluation.video import EpisodeRecorder, VideoConfig, caption
from sadem.policies.scripted import ScriptedPolicy
from sadem.sim.rendering import RenderingUnavailable


def test_the_caption_says_what_the_episode_is_and_how_it_ended():
    info = {"object": "box", "stiffness": "soft", "k_s": 80.4, "action_type": "flip"}
    text = caption(info, 3, 0.052, "success")
    assert text == "box (soft, k_s 80 N/m) | flip | step 3 | 5.2 cm to target | success"
    rigid = {**info, "stiffness": "rigid", "k_s": float("inf")}
    assert caption(rigid, 1, 0.1).startswith("box (rigid) | flip | step 1")


def test_bad_video_settings_are_refused():
    with pytest.raises(ValueError, match="unknown video format 'avi'"):
        VideoConfig(format="avi")
    with pytest.raises(ValueError, match="must be >= 1"):
        VideoConfig(fps=0)


def test_a_failed_gl_start_is_not_tried_again(monkeypatch):
    import mujoco

    from sadem.sim import rendering

    calls = []

    def no_gl(*args, **kwargs):
        calls.append(args)
        raise RuntimeError("no display")

    monkeypatch.setattr(rendering, "_failure", None)
    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    for _ in range(2):
        with pytest.raises(RenderingUnavailable, match="MUJOCO_GL=osmesa.*no display"):
            rendering.open_renderer(model, 64, 64)
    assert len(calls) == 1


def test_an_episode_is_filmed_with_captions_at_the_chosen_size(tmp_path):
    from PIL import Image

    env = gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64).unwrapped
    env.reset(seed=0)
    try:
        recorder = EpisodeRecorder(env, VideoConfig(width=240, height=180, fps=10))
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    try:
        options = {"stiffness": "rigid", "action_type": "poke"}
        result, path = recorder.record(ScriptedPolicy(), 3, options, tmp_path / "ep")
    finally:
        recorder.close()
        env.close()
    assert path == tmp_path / "ep.gif" and result.steps >= 1
    with Image.open(path) as gif:
        assert gif.size == (240, 180) and gif.info["duration"] == 100
        assert gif.n_frames >= result.steps + 10  # a frame a step, more during motion, the held end
        gif.seek(0)
        top = np.asarray(gif.convert("RGB"))[:8]
    # The caption band is dark with light text.
    assert top.mean() < 60 and top.max() > 200
