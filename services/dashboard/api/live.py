"""``/ws``: the swarm snapshot pushed at ``update_hz``; always the latest state, never a backlog."""

from __future__ import annotations

import asyncio
import json

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

router = APIRouter()


@router.websocket("/ws")
async def live(websocket: WebSocket) -> None:
    await websocket.accept()
    period = 1.0 / websocket.app.state.update_hz
    try:
        while True:
            # build the snapshot just before sending: a slow client gets fewer, never stale, frames
            await websocket.send_text(json.dumps(websocket.app.state.swarm.swarm()))
            await asyncio.sleep(period)
    except (WebSocketDisconnect, RuntimeError):
        return
