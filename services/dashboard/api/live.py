"""``/ws``: the swarm snapshot pushed at ``update_hz``; always the latest state, never a backlog. Every
client gets the same JSON text, built once per period however many are connected."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

router = APIRouter()


@router.websocket("/ws")
async def live(websocket: WebSocket) -> None:
    await websocket.accept()
    period = 1.0 / websocket.app.state.update_hz
    try:
        while True:
            await websocket.send_text(websocket.app.state.swarm.snapshot_json())
            await asyncio.sleep(period)
    except (WebSocketDisconnect, RuntimeError):
        return
