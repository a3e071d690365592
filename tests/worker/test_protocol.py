"""Frames of the worker protocol over a real socket pair."""

from __future__ import annotations

import asyncio
import socket
import struct

import numpy as np
import orjson
import pytest

from services.protocol import HEADER, MAX_FRAME, AsyncWorkerConnection, BlockingChannel, ProtocolError, encode


def test_blocking_round_trip_carries_numpy_and_nested_data() -> None:
    a, b = socket.socketpair()
    with a, b:
        BlockingChannel(a).send({"x": np.arange(6, dtype=np.float64).reshape(2, 3), "s": "ü", "n": None})
        assert BlockingChannel(b).recv() == {"x": [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]], "s": "ü", "n": None}


def test_end_of_file_reads_as_none_and_truncated_frames_too() -> None:
    a, b = socket.socketpair()
    a.sendall(HEADER.pack(10) + b"{")
    a.close()
    with b:
        assert BlockingChannel(b).recv() is None


def test_oversized_header_is_refused() -> None:
    a, b = socket.socketpair()
    with a, b:
        a.sendall(struct.pack("!I", MAX_FRAME + 1))
        with pytest.raises(ProtocolError, match="at most"):
            BlockingChannel(b).recv()


def test_unserialisable_payload_raises_type_error() -> None:
    with pytest.raises(TypeError):
        encode({"x": object()})


async def test_async_connection_matches_replies_and_passes_heartbeats() -> None:
    a, b = socket.socketpair()
    beats: list[dict[str, object]] = []
    conn = await AsyncWorkerConnection.open(a, beats.append)
    peer = BlockingChannel(b)

    def serve_two() -> None:
        reqs = [peer.recv(), peer.recv()]
        peer.send({"hb": 1, "rss": 5, "busy": True})
        for req in reversed(reqs):  # answer out of order
            assert isinstance(req, dict)
            peer.send({"id": req["id"], "ok": True, "result": req["args"]["v"], "health": None})

    server = asyncio.get_running_loop().run_in_executor(None, serve_two)
    r1, r2 = await asyncio.gather(conn.call("x", {"v": 1}, 5), conn.call("x", {"v": 2}, 5))
    await server
    assert (r1, r2) == ((1, None), (2, None))
    assert beats == [{"hb": 1, "rss": 5, "busy": True}]
    b.close()
    await asyncio.wait_for(conn.closed.wait(), 2)
    with pytest.raises(Exception, match="closed"):
        await conn.call("x", {}, 1)
    await conn.close()


def test_encode_accepts_non_contiguous_arrays_and_numpy_scalars() -> None:
    grid = np.arange(12.0).reshape(3, 4)
    frame = encode({"t": grid.T, "col": grid[:, 1], "s": np.float32(1.5), "i": np.int64(7)})
    body = orjson.loads(frame[HEADER.size:])
    assert body["t"] == grid.T.tolist() and body["col"] == [1.0, 5.0, 9.0]
    assert body["s"] == 1.5 and body["i"] == 7
