"""The live view's gate (acld_bringup.foxglove_gate) in-process, in front of a real
foxglove-sdk server: Origin, token, both subprotocols, frames relayed both ways, and the SDK's
own TLS port closed to any client that does not trust the certificate made at start."""

from __future__ import annotations

import json
import ssl

import pytest

foxglove = pytest.importorskip("foxglove")

from websockets.exceptions import InvalidMessage, InvalidStatus  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from acld_bringup.certificates import self_signed  # noqa: E402
from acld_bringup.foxglove_gate import Admission, Gate, trusting  # noqa: E402

HOST = "127.0.0.1"


def test_admission_refuses_foreign_origins_and_missing_tokens():
    open_gate = Admission.of(["", "http://localhost:8080"])
    assert open_gate.refusal(None, "/") is None
    assert open_gate.refusal("http://localhost:8080", "/") is None
    assert open_gate.refusal("http://evil.example.com", "/") == (
        "origin 'http://evil.example.com' is not allowed (allowed_origins: http://localhost:8080)"
    )
    assert "allowed_origins: none" in Admission.of().refusal("null", "/")
    locked = Admission.of((), "s3cret")
    assert locked.refusal(None, "/?token=s3cret") is None
    assert "a token is required" in locked.refusal(None, "/")
    assert "a token is required" in locked.refusal(None, "/?token=s3cre")


@pytest.fixture
def gated():
    cert, key = self_signed(HOST)
    context = foxglove.Context()
    channel = foxglove.Channel("/probe", message_encoding="json", context=context)
    server = foxglove.start_server(
        name="gated", host=HOST, port=0, context=context, tls_cert=cert, tls_key=key
    )
    gate = Gate(HOST, 0, server.port, trusting(cert), Admission.of(["https://app.foxglove.dev"], "tok"))
    gate.start()
    try:
        yield gate, server, channel
    finally:
        gate.stop()
        server.stop()


def receive_json(ws, op, timeout_s=10.0):
    while True:
        message = ws.recv(timeout=timeout_s)
        if isinstance(message, str) and json.loads(message).get("op") == op:
            return json.loads(message)


@pytest.mark.parametrize("subprotocol", ["foxglove.sdk.v1", "foxglove.websocket.v1"])
def test_both_subprotocols_are_relayed_frame_for_frame(gated, subprotocol):
    gate, _, channel = gated
    ws = connect(f"ws://{HOST}:{gate.port}/?token=tok", subprotocols=[subprotocol], open_timeout=10)
    try:
        assert ws.subprotocol == subprotocol
        assert receive_json(ws, "serverInfo")["name"] == "gated"
        advertised = receive_json(ws, "advertise")["channels"]
        (probe,) = [c for c in advertised if c["topic"] == "/probe"]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": probe["id"]}]}))
        payload = b'{"x": 1.5}'
        for _ in range(200):  # until the SDK has taken the subscription and sends the message
            channel.log(payload)
            try:
                frame = ws.recv(timeout=0.05)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 1:
                assert int.from_bytes(frame[1:5], "little") == 7 and frame[13:] == payload
                break
        else:
            pytest.fail("no message data relayed")
    finally:
        ws.close()
    assert gate.counts.admitted == 1 and gate.counts.by_subprotocol == {subprotocol: 1}


def test_a_foreign_origin_a_missing_token_and_an_unknown_subprotocol_are_refused(gated):
    gate, _, _ = gated
    for url, origin, protocols, status in (
        (f"ws://{HOST}:{gate.port}/?token=tok", "http://evil.example.com", ["foxglove.sdk.v1"], 403),
        (f"ws://{HOST}:{gate.port}/", None, ["foxglove.sdk.v1"], 403),
        (f"ws://{HOST}:{gate.port}/?token=tok", None, ["chat"], 400),
    ):
        with pytest.raises(InvalidStatus) as refused:
            connect(url, subprotocols=protocols, origin=origin, open_timeout=10)
        assert refused.value.response.status_code == status
    assert gate.counts.refused == 2 and gate.counts.admitted == 0
    assert gate.counts.last_refusal.startswith("a token is required")
    allowed = connect(
        f"ws://{HOST}:{gate.port}/?token=tok",
        subprotocols=["foxglove.sdk.v1"],
        origin="https://app.foxglove.dev",
        open_timeout=10,
    )
    allowed.close()


def test_the_sdk_port_itself_takes_no_client_that_does_not_trust_its_certificate(gated):
    _, server, _ = gated
    with pytest.raises(ssl.SSLCertVerificationError):
        connect(f"wss://{HOST}:{server.port}", ssl=ssl.create_default_context(), open_timeout=10)
    with pytest.raises(InvalidMessage):  # plain ws to a TLS port: no handshake
        connect(f"ws://{HOST}:{server.port}", open_timeout=10)


def test_a_busy_port_is_an_oserror_at_start():
    import socket

    with socket.socket() as taken:
        taken.bind((HOST, 0))
        taken.listen()
        cert, _ = self_signed(HOST)
        gate = Gate(HOST, taken.getsockname()[1], 1, trusting(cert), Admission.of())
        with pytest.raises(OSError):
            gate.start()
