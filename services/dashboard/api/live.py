"""``/ws``: the swarm snapshot, paced by the client: one on connecting, then one each time the client says
it has drawn the last (any short text message), at most ``update_hz``. A page that draws slowly, or sits in
a background tab, gets fewer snapshots, never a backlog of old ones. Every client gets the same JSON text,
built once per period however many are connected."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

router = APIRouter()


@router.websocket("/ws")
async def live(websocket: WebSocket) -> None:
    await websocket.accept()
    period = 1.0 / websocket.app.state.update_hz
    clock = asyncio.get_running_loop().time
    try:
        while True:
            sent = clock()
            await websocket.send_text(websocket.app.state.swarm.snapshot_json())
            if (await websocket.receive())["type"] == "websocket.disconnect":  # else: drawn, send the next
                return
            await asyncio.sleep(max(0.0, period - (clock() - sent)))
    except (WebSocketDisconnect, RuntimeError):
        return
