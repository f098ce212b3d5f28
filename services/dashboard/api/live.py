"""``/ws``: the swarm snapshot, paced by the client: one on connecting, then one each time the client says
it has drawn the last (any short text message): the first snapshot built after it said so, at most
``update_hz``. A page that draws slowly, or sits in a background tab, gets fewer snapshots, never a backlog of
old ones, and never one older than it asked for. Every client waiting gets the same JSON text, built once
per period however many are connected."""

from __future__ import annotations

import asyncio
import math
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

router = APIRouter()


@router.websocket("/ws")
async def live(websocket: WebSocket) -> None:
    await websocket.accept()
    swarm = websocket.app.state.swarm
    asked = -math.inf  # the first at once: whatever snapshot there is
    try:
        while True:
            snapshot = swarm.snapshot_since(asked)
            while not isinstance(snapshot, str):  # the last was built before we asked: wait for the next
                await asyncio.sleep(snapshot)
                snapshot = swarm.snapshot_since(asked)
            await websocket.send_text(snapshot)
            if (await websocket.receive())["type"] == "websocket.disconnect":  # else: drawn, send the next
                return
            asked = time.monotonic()
    except (WebSocketDisconnect, RuntimeError):
        return
