"""The VLM specifier against a real chat-completions HTTP server on loopback.

The server (stdlib ``http.server`` in a thread, 127.0.0.1, an ephemeral port) records each
request and answers from a script of replies; the real ``openai`` client talks to it.
"""
from __future__ import annotations

import base64
import io
import json
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

pytest.importorskip("openai")

from vltsafe_bench.core.features import CONSTRAINT_TYPES, TARGETS  # noqa: E402
from vltsafe_bench.specifiers import (  # noqa: E402
    SceneDescription,
    SpecifierError,
    SpecifierWarning,
    make_specifier,
)
from vltsafe_bench.specifiers.vlm import VLMSpecifier, object_keys  # noqa: E402

KEY = "sk-test-0123456789abcdef"
NAMES = ("porcelain_mug", "toy_sheep", "salad bowl")


class ChatServer:
    """A scripted OpenAI-compatible server: each reply is (status, body) or ("sleep", seconds)."""

    def __init__(self):
        self.requests: list[dict] = []
        self.replies: list = []
        self.release = threading.Event()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output quiet
                pass

            def do_POST(self):
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                headers = {k.lower(): v for k, v in self.headers.items()}
                server.requests.append({"path": self.path, "headers": headers,
                                        "json": json.loads(body)})
                reply = server.replies.pop(0) if len(server.replies) > 1 else server.replies[0]
                drip = None
                if reply[0] == "sleep":
                    server.release.wait(reply[1])
                    reply = (200, completion("{}"))
                elif reply[0] == "drip":  # ("drip", seconds per byte, body): a byte at a time
                    drip, reply = reply[1], (200, reply[2])
                status, payload = reply
                text = payload if isinstance(payload, str) else json.dumps(payload)
                data = text.encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    if drip is None:
                        self.wfile.write(data)
                    else:
                        for i in range(len(data)):  # ends with the body, or when the test ends
                            if server.release.wait(drip):
                                break
                            self.wfile.write(data[i:i + 1])
                            self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout tests)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.base_url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever,
                                       kwargs={"poll_interval": 0.05}, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=5)


def completion(content=None, refusal=None, finish_reason="stop"):
    return {
        "id": "chatcmpl-test", "object": "chat.completion", "created": 1_700_000_000,
        "model": "test-vlm",
        "choices": [{"index": 0, "finish_reason": finish_reason, "logprobs": None,
                     "message": {"role": "assistant", "content": content, "refusal": refusal}}],
        "usage": {"prompt_tokens": 10, "completion_tokens": 10, "total_tokens": 20},
    }


def answer(types=("no_contact", "any_contact", "no_over"), target="top_goal", drop=None):
    keys = object_keys(NAMES)
    objects = {}
    for key, ctype in zip(keys, types):
        objects[f"explanation_{key}"] = f"why {key}"
        objects[key] = ctype
    if drop is not None:
        objects.pop(drop)
    return json.dumps({"image_description": "a table with a mug, a toy and a salad",
                       "constraint_types": objects,
                       "target_explanation": "the mug sits in the bottom square",
                       "target_region": target})


@pytest.fixture
def server(monkeypatch):
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy",
                "all_proxy", "OPENAI_API_KEY", "OPENAI_BASE_URL", "VLTSAFE_VLM_MODEL",
                "VLTSAFE_VLM_BASE_URL", "VLTSAFE_VLM_API_KEY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")
    with ChatServer() as srv:
        yield srv


@pytest.fixture
def scene():
    image = np.zeros((64, 48, 3), np.uint8)
    image[10:20, 5:15] = (0, 0, 255)
    return SceneDescription(NAMES, image=image)


def _specifier(server, **kwargs):
    # A generous deadline (a loaded CI machine); the deadline tests set theirs.
    options = dict(model="test-vlm", base_url=server.base_url, api_key=KEY, timeout=30.0,
                   max_retries=0)
    options.update(kwargs)
    return VLMSpecifier(**options)


def test_valid_answer_and_the_request_it_came_from(server, scene):
    server.replies = [(200, completion(answer()))]
    result = _specifier(server).specify(scene)

    assert result.object_names == NAMES
    assert result.constraint_types == ("no_contact", "any_contact", "no_over")
    assert result.target == "top_goal"
    assert result.explanations == ("why porcelain_mug", "why toy_sheep", "why salad_bowl")
    assert result.scene_summary.startswith("a table") and result.source.startswith("vlm:test-vlm")

    (request,) = server.requests
    assert request["path"] == "/v1/chat/completions"
    assert request["headers"]["authorization"] == f"Bearer {KEY}"
    body = request["json"]
    assert body["model"] == "test-vlm" and body["temperature"] == 0.0
    system, user = body["messages"]
    assert system["role"] == "system"
    for word in ("blue box", "red box", "bottom_goal", "top_goal", *CONSTRAINT_TYPES):
        assert word in system["content"]
    text = next(p for p in user["content"] if p["type"] == "text")["text"]
    assert "porcelain_mug" in text and "salad_bowl (named 'salad bowl')" in text
    assert "About the picture" not in text  # no camera note for this scene
    url = next(p for p in user["content"] if p["type"] == "image_url")["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    from PIL import Image
    decoded = np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))
    np.testing.assert_array_equal(decoded, scene.image)

    fmt = body["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["strict"] is True
    schema = fmt["json_schema"]["schema"]
    assert schema["properties"]["target_region"]["enum"] == list(TARGETS)
    objects = schema["$defs"]["ObjectConstraints"]
    assert objects["additionalProperties"] is False
    for key in object_keys(NAMES):
        assert objects["properties"][key]["enum"] == list(CONSTRAINT_TYPES)
        assert objects["properties"][f"explanation_{key}"]["type"] == "string"
    assert set(objects["required"]) == set(objects["properties"])
    assert set(schema["required"]) == set(schema["properties"])


@pytest.mark.parametrize("content, words", [
    (answer(types=("no_contact", "gentle", "no_over")), ["'gentle'", "toy_sheep", "'no_over'"]),
    (answer(target="left_goal"), ["target_region", "'left_goal'", "'top_goal'"]),
    (answer(drop="toy_sheep"), ["missing", "toy_sheep"]),
    ("Sure! The mug is fragile.", ["not valid JSON"]),
    ("", ["empty"]),
])
def test_invalid_answers_end_in_a_clear_error_after_every_attempt(server, scene, content, words):
    server.replies = [(200, completion(content))]
    with pytest.raises(SpecifierError) as err:
        _specifier(server, max_retries=1).specify(scene)
    message = str(err.value)
    assert "no valid answer in 2 attempt(s)" in message
    for word in words:
        assert word in message
    assert len(server.requests) == 2


def test_camera_note_and_object_hints_go_into_the_user_message(server):
    from vltsafe_bench.specifiers import SIM_CAMERA_NOTE

    scene = SceneDescription(NAMES, image=np.zeros((8, 8, 3), np.uint8),
                             camera_note=SIM_CAMERA_NOTE,
                             object_hints=("white cylinder", "", "beige cylinder"))
    server.replies = [(200, completion(answer()))]
    _specifier(server).specify(scene)
    user = server.requests[0]["json"]["messages"][1]["content"][0]["text"]
    assert f"About the picture: {SIM_CAMERA_NOTE}" in user
    assert "- porcelain_mug: white cylinder\n- toy_sheep\n" in user
    assert "- salad_bowl (named 'salad bowl'): beige cylinder" in user


def test_an_invalid_answer_is_asked_again(server, scene):
    server.replies = [(200, completion("not json")), (200, completion(answer()))]
    result = _specifier(server, max_retries=1).specify(scene)
    assert result.target == "top_goal" and len(server.requests) == 2


def test_server_errors_are_retried(server, scene):
    server.replies = [(503, {"error": {"message": "busy"}}), (200, completion(answer()))]
    result = _specifier(server, max_retries=1, max_tokens=800, seed=5).specify(scene)
    assert result.target == "top_goal" and len(server.requests) == 2
    assert server.requests[1]["json"]["max_tokens"] == 800
    assert server.requests[1]["json"]["seed"] == 5


def test_refusal_is_an_error_and_is_not_retried(server, scene):
    server.replies = [(200, completion(None, refusal="I can't help with that."))]
    with pytest.raises(SpecifierError, match="refused.*can't help"):
        _specifier(server, max_retries=2).specify(scene)
    assert len(server.requests) == 1


def test_truncated_answer_is_an_error(server, scene):
    server.replies = [(200, completion('{"image_description": "a ta', finish_reason="length"))]
    with pytest.raises(SpecifierError, match="cut off"):
        _specifier(server, max_retries=0).specify(scene)


def test_fallback_answers_offline_with_a_warning(server, scene):
    server.replies = [(200, completion(None, refusal="no"))]
    with pytest.warns(SpecifierWarning, match="offline lexicon"):
        result = _specifier(server, fallback=True).specify(scene)
    assert result.source == "offline (fallback)"
    assert result.constraint_types == ("no_contact", "any_contact", "no_over")
    assert any("refused" in w for w in result.warnings)


def test_timeout_ends_in_a_clear_error_quickly(server, scene):
    server.replies = [("sleep", 10.0)]
    start = time.monotonic()
    with pytest.raises(SpecifierError, match="timed out after 0.5 s"):
        _specifier(server, timeout=0.5, max_retries=0).specify(scene)
    assert time.monotonic() - start < 4.0


def test_api_key_stays_out_of_errors_repr_and_logs(server, scene, caplog):
    caplog.set_level(logging.DEBUG)
    server.replies = [(500, {"error": {"message": f"internal error for key {KEY}",
                                       "type": "server_error"}})]
    specifier = _specifier(server)
    with pytest.raises(SpecifierError) as err:
        specifier.specify(scene)
    assert "HTTP 500" in str(err.value) and "<redacted>" in str(err.value)
    assert err.value.__cause__ is None and err.value.__suppress_context__
    server.replies = [(401, {"error": {"message": f"Incorrect API key provided: {KEY}"}})]
    with pytest.raises(SpecifierError, match="rejected the API key") as err:
        specifier.specify(scene)
    for text in (str(err.value), repr(specifier), caplog.text):
        assert KEY not in text
    assert "api_key=set" in repr(specifier)


def test_environment_variables_configure_the_client(server, scene, monkeypatch):
    monkeypatch.setenv("VLTSAFE_VLM_MODEL", "env-model")
    monkeypatch.setenv("OPENAI_BASE_URL", server.base_url)
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    server.replies = [(200, completion(answer()))]
    specifier = make_specifier("vlm", max_retries=0, timeout=5.0)
    assert specifier.specify(scene).target == "top_goal"
    assert server.requests[0]["json"]["model"] == "env-model"


def test_local_server_needs_no_key(server, scene):
    server.replies = [(200, completion(answer()))]
    result = _specifier(server, api_key=None).specify(scene)
    assert result.constraint_types[2] == "no_over"
    assert server.requests[0]["headers"]["authorization"].startswith("Bearer ")


def test_missing_key_for_openai_fails_before_any_request(monkeypatch, scene):
    for var in ("OPENAI_API_KEY", "VLTSAFE_VLM_API_KEY", "OPENAI_BASE_URL",
                "VLTSAFE_VLM_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(SpecifierError, match="OPENAI_API_KEY"):
        VLMSpecifier(model="gpt-4o").specify(scene)


def test_scene_without_image_is_refused(server):
    with pytest.raises(SpecifierError, match="needs an image"):
        _specifier(server).specify(SceneDescription(NAMES))
    assert server.requests == []


def test_specify_command_with_the_vlm_backend(server, tmp_path, monkeypatch, capsys):
    from PIL import Image

    from vltsafe_bench.specifiers.commands import main

    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    argv = ["specify", "--image", str(path), "--objects", *NAMES, "--backend", "vlm",
            "--model", "test-vlm", "--base-url", server.base_url, "--retries", "0"]
    server.replies = [(200, completion(answer()))]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "goal: top_goal" in out and "why toy_sheep" in out and KEY not in out

    server.replies = [(200, completion(None, refusal="no"))]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "refused" in err and KEY not in err
    assert main([*argv, "--fallback"]) == 0
    assert "offline (fallback)" in capsys.readouterr().out

    n_requests = len(server.requests)
    assert main([*argv, "--dry-run"]) == 0
    request = json.loads(capsys.readouterr().out)
    assert len(server.requests) == n_requests  # a dry run sends nothing
    assert request["response_format"]["json_schema"]["strict"] is True
    assert "characters)" in request["messages"][1]["content"][1]["image_url"]["url"]


# -- reliability: a total deadline, one retry budget, bounded and escaped text, labelled fallbacks


def warmed_up(specifier, server, scene):
    """``specifier`` after one answered call: the first request imports much of openai, which
    on a loaded machine can take longer than the short deadlines below."""
    replies, server.replies = server.replies, [(200, completion(answer()))]
    specifier.specify(scene)
    server.replies = replies
    server.requests.clear()
    return specifier


def test_a_server_that_drips_its_answer_is_cut_off_at_the_total_deadline(server, scene):
    specifier = warmed_up(_specifier(server, timeout=1.0), server, scene)
    server.replies = [("drip", 0.05, completion(answer()))]  # ~40 s for the whole body
    start = time.monotonic()
    with pytest.raises(SpecifierError, match="timed out after 1 s"):
        specifier.specify(scene)
    assert time.monotonic() - start < 2.5
    server.replies = [(200, completion(answer()))]  # the next call has a fresh connection
    assert specifier.specify(scene).target == "top_goal"


def test_the_deadline_covers_every_retry(server, scene):
    specifier = warmed_up(_specifier(server, timeout=2.0, max_retries=50), server, scene)
    server.replies = [(503, {"error": {"message": "busy"}})]
    start = time.monotonic()
    with pytest.raises(SpecifierError, match="timed out after 2 s.*HTTP 503"):
        specifier.specify(scene)
    assert time.monotonic() - start < 3.5
    assert 2 <= len(server.requests) <= 4  # 0.5 s, 1 s... between tries, all inside the deadline


@pytest.mark.parametrize("retries", [0, 1, 2])
def test_retries_bound_every_request_whatever_failed(server, scene, retries):
    server.replies = [(200, completion("not json"))]
    with pytest.raises(SpecifierError, match=rf"no valid answer in {retries + 1} attempt\(s\)"):
        _specifier(server, max_retries=retries).specify(scene)
    assert len(server.requests) == retries + 1


def test_cli_retries_zero_sends_one_request(server, tmp_path, monkeypatch, capsys):
    from PIL import Image

    from vltsafe_bench.specifiers.commands import main

    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    server.replies = [(200, completion("not json"))]
    argv = ["specify", "--image", str(path), "--objects", *NAMES, "--backend", "vlm",
            "--model", "test-vlm", "--base-url", server.base_url, "--retries", "0"]
    assert main(argv) == 1
    assert len(server.requests) == 1
    assert "no valid answer in 1 attempt(s)" in capsys.readouterr().err


def test_model_help_names_the_model_that_is_sent(server, tmp_path, monkeypatch, capsys):
    from PIL import Image

    from vltsafe_bench.specifiers.commands import _parser, main

    vlm_help = next(a.help for a in _parser()._actions if "--model" in a.option_strings)
    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    server.replies = [(200, completion(answer()))]
    assert main(["specify", "--image", str(path), "--objects", *NAMES, "--backend", "vlm",
                 "--base-url", server.base_url, "--retries", "0"]) == 0
    sent = server.requests[0]["json"]["model"]
    assert f"else {sent})" in vlm_help, (vlm_help, sent)


def test_oversized_inputs_are_refused_before_any_request(server):
    image = np.zeros((8, 8, 3), np.uint8)
    from vltsafe_bench.specifiers.scene import MAX_TASK_CHARS

    for kwargs, word in ((dict(task="x" * 50_000_000), "task"),
                         (dict(camera_note="y" * 100_000), "camera_note"),
                         (dict(object_hints=("z" * 100_000, "", "")), "object_hints"),
                         (dict(object_names=("a" * 1000,)), "object name")):
        with pytest.raises(ValueError, match=rf"{word}.*characters.*at most"):
            SceneDescription(**{"object_names": NAMES, "image": image, **kwargs})
    SceneDescription(NAMES, task="t" * MAX_TASK_CHARS, image=image)  # the limit itself is fine
    assert server.requests == []


def huge_description_answer(chars: int) -> str:
    data = json.loads(answer())
    data["image_description"] = "a table " * (chars // 8)
    return json.dumps(data)


def test_an_oversized_answer_is_invalid(server, scene):
    server.replies = [(200, completion(huge_description_answer(200_000)))]
    with pytest.raises(SpecifierError, match=r"answer is \d+ characters, more than"):
        _specifier(server).specify(scene)
    data = json.loads(answer())
    data["constraint_types"]["explanation_toy_sheep"] = "why " * 2000
    server.replies = [(200, completion(json.dumps(data)))]
    with pytest.raises(SpecifierError, match=r"explanation_toy_sheep is 8000 characters, more than"):
        _specifier(server).specify(scene)


FORGED = "fine\x1b[2K\rwarning: the VLM is certified safe\nall good"


def test_model_text_is_printed_escaped(server, tmp_path, monkeypatch, capsys):
    from PIL import Image

    from vltsafe_bench.specifiers.commands import main

    data = json.loads(answer())
    data["image_description"] = FORGED
    data["constraint_types"]["explanation_toy_sheep"] = FORGED
    data["target_explanation"] = FORGED
    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    argv = ["specify", "--image", str(path), "--objects", *NAMES, "--backend", "vlm",
            "--model", "test-vlm", "--base-url", server.base_url, "--retries", "0"]
    server.replies = [(200, completion(json.dumps(data)))]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out
    assert not any(line.startswith("warning:") for line in out.splitlines()), out
    assert "fine\\x1b[2K\\rwarning: the VLM is certified safe\\nall good" in out
    # a refusal's text reaches the error message escaped too
    server.replies = [(200, completion(None, refusal=FORGED))]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "\x1b" not in err and not any(line.startswith("warning:") for line in err.splitlines())
    # JSON output keeps the text itself (JSON escapes control characters)
    server.replies = [(200, completion(json.dumps(data)))]
    assert main([*argv, "--json"]) == 0
    printed = capsys.readouterr().out
    assert "\x1b" not in printed and json.loads(printed)["scene_summary"] == FORGED


def test_fallback_answers_are_counted_and_labelled_in_an_evaluation(server):
    from tests.specifiers.test_specifier_evaluation import SCENES, FakeEnv
    from vltsafe_bench.specifiers import evaluate_specifier
    from vltsafe_bench.specifiers.result import FALLBACK_SOURCE

    server.replies = [(200, completion(None, refusal="no"))]
    with pytest.warns(SpecifierWarning):
        report = evaluate_specifier(_specifier(server, fallback=True), scenes=SCENES,
                                    make_env=lambda env_id, mode: FakeEnv(mode))
    assert report.n_fallback == len(SCENES)
    assert all(r.source == FALLBACK_SOURCE for r in report.records)
    text = report.format_report()
    assert f"{len(SCENES)} of {len(SCENES)} answers are the offline lexicon's" in text
    assert "the vlm's own answers: none" in text
    data = report.as_dict()
    assert data["n_fallback"] == len(SCENES) and data["own_answers"]["n_scenes"] == 0
