"""Fake Crazyradio PA dongles at pyusb's seam: ``usb.core.find(idVendor=0x1915, idProduct=0x7777)`` returns
them, so **unmodified cflib** (its ``Crazyradio`` driver, ``RadioManager``'s shared dongles, its link threads'
polling and safelink) runs every ``radio://`` path. Each dongle carries its packets to the "air", a UDP port
where the fake Crazyflies listen (tests/support/fake_crazyflie.py ``--air``), which routes each one by channel,
data rate and address and answers with the drone's ack (its downlink packet).

A dongle costs what a real one does: ``TRANSFER_S`` per packet and its ack (a PA does about 1000 a second),
``VENDOR_REQUEST_S`` per control request (cflib sends one whenever channel, address or data rate changes, so
links sharing a dongle pay one per packet). It counts both and sends its counts with each packet.

Installed in a process by ``tests/support/fake_usb/sitecustomize.py`` when ``$SWARMPATH_FAKE_CRAZYRADIO``
names the air (``127.0.0.1:PORT[,DONGLES]``); nothing of it is in the product.
"""

from __future__ import annotations

import os
import socket
import struct
import threading
import time

import usb.core

ENV = "SWARMPATH_FAKE_CRAZYRADIO"
VENDOR_ID, PRODUCT_ID = 0x1915, 0x7777
FIRMWARE_BCD = 0x0053
"""Crazyradio PA firmware 0.53, as ``bcdDevice`` (cflib reads 0.53)."""
TRANSFER_S = 0.001
"""One bulk packet out and its ack back [s]."""
VENDOR_REQUEST_S = 0.0005
"""One control transfer (set channel, address, data rate, ARC, ...) [s]."""
RETRY_S = 0.00065
"""One automatic retry of a packet that got no ack, with acks enabled [s]: the wait for an ack of up to 32 bytes
(ARD; the firmware's default, which cflib sets, and at 2 Mbit/s the nRF24's at least 500 us for such an ack)
and the packet sent again (~150 us on air). A broadcast is never acked: the dongle retries it ARC times."""
DEFAULT_ARC = 3
"""Retries of an unacked packet, the firmware's default (cflib sets it too)."""
AIR_TIMEOUT_S = 0.5
"""No answer from the air this long: the packet was lost (a real dongle reports no ack)."""
SET_RADIO_CHANNEL, SET_RADIO_ADDRESS, SET_DATA_RATE, SET_RADIO_ARC, ACK_ENABLE = 0x01, 0x02, 0x03, 0x06, 0x10
DATAGRAM = struct.Struct("<BBBBB5sIIQ")
"""To the air: dongle, channel, data rate, ack enabled, retries (ARC), address, transfers, vendor requests, time
the dongle was busy so far [us] (transfers and requests, as they really took here); then the packet."""
NO_ACK = bytes([0])
ACKED_BIT = 0x01
"""Bit 0 of the status byte the dongle answers with: the packet was acked."""


class _Context:
    def dispose(self, _device: object) -> None:  # ``usb.util.dispose_resources`` calls it
        pass


class FakeDongle:
    """One dongle, as pyusb's ``Device`` looks to cflib."""

    def __init__(self, index: int, air: tuple[str, int]) -> None:
        self.index, self.air = index, air
        self.serial_number = f"FAKE{index:04d}"
        self.bcdDevice = FIRMWARE_BCD
        self.idVendor, self.idProduct = VENDOR_ID, PRODUCT_ID
        self._ctx = _Context()
        self.channel, self.datarate, self.address, self.ack_enabled = 2, 2, bytes([0xE7] * 5), True
        self.arc = DEFAULT_ARC
        self.transfers = self.vendor_requests = 0
        self.busy_us = 0
        self._busy_until = 0.0
        self._ack = NO_ACK
        self._lock = threading.Lock()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.settimeout(AIR_TIMEOUT_S)

    def _spend(self, seconds: float) -> None:
        """Hold the caller until the dongle would be done: its transfers are one at a time."""
        start = max(time.perf_counter(), self._busy_until)
        self._busy_until = start + seconds
        while (left := self._busy_until - time.perf_counter()) > 0:
            time.sleep(left)

    # pyusb's Device
    def set_configuration(self, _configuration: int = 1) -> None:
        pass

    def reset(self) -> None:
        pass

    def ctrl_transfer(self, bmRequestType: int, bRequest: int, wValue: int = 0, wIndex: int = 0,
                      data_or_wLength: object = None, timeout: int | None = None) -> int | bytes:
        with self._lock:
            self.vendor_requests += 1
            started = time.perf_counter()
            if bRequest == SET_RADIO_CHANNEL:
                self.channel = wValue
            elif bRequest == SET_RADIO_ADDRESS:
                self.address = bytes(data_or_wLength)  # type: ignore[arg-type]
            elif bRequest == SET_DATA_RATE:
                self.datarate = wValue
            elif bRequest == ACK_ENABLE:
                self.ack_enabled = bool(wValue)
            elif bRequest == SET_RADIO_ARC:
                self.arc = wValue
            self._spend(VENDOR_REQUEST_S)
            self.busy_us += round((time.perf_counter() - started) * 1e6)
        if bmRequestType & 0x80:  # a read (the firmware's channel scan): nothing found
            return bytes(int(data_or_wLength or 0))  # type: ignore[call-overload]
        return 0

    def write(self, endpoint: int, data: object, timeout: int | None = None) -> int:
        packet = bytes(data)  # type: ignore[arg-type]
        with self._lock:
            self.transfers += 1
            started = time.perf_counter()
            head = DATAGRAM.pack(self.index, self.channel, self.datarate, self.ack_enabled, self.arc, self.address,
                                 self.transfers, self.vendor_requests, self.busy_us)
            self._sock.sendto(head + packet, self.air)
            try:
                self._ack = self._sock.recv(64)
            except TimeoutError:
                self._ack = NO_ACK
            retries = self.arc if self.ack_enabled and not self._ack[0] & ACKED_BIT else 0
            self._spend(max(0.0, TRANSFER_S + retries * RETRY_S - (time.perf_counter() - started)))
            self.busy_us += round((time.perf_counter() - started) * 1e6)
        return len(packet)

    def read(self, endpoint: int, size: int, timeout: int | None = None) -> bytes:
        return self._ack[:size]


def install(spec: str) -> list[FakeDongle]:
    """Make ``usb.core.find`` return ``DONGLES`` fake dongles talking to the air at ``HOST:PORT``."""
    address, _, count = spec.partition(",")
    host, _, port = address.rpartition(":")
    dongles = [FakeDongle(i, (host, int(port))) for i in range(int(count or 1))]
    real_find = usb.core.find

    def find(*args: object, **kwargs: object) -> object:
        if kwargs.get("idVendor") == VENDOR_ID and kwargs.get("idProduct") == PRODUCT_ID:
            return list(dongles) if kwargs.get("find_all") else dongles[0]
        return real_find(*args, **kwargs)

    usb.core.find = find
    return dongles


if os.environ.get(ENV):
    install(os.environ[ENV])
