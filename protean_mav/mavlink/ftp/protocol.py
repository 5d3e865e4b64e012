"""The FILE_TRANSFER_PROTOCOL payload: header layout, opcodes, NAK error codes.

Layout (MAVLink developer guide, ``en/services/ftp.md``; the same offsets in ArduPilot's
``libraries/GCS_MAVLink/GCS_FTP.cpp`` and MAVSDK's ``mavlink_ftp_client.cpp``), little
endian, 251 bytes in all:

====== ============== ==============================================================
offset field          meaning
====== ============== ==============================================================
0      seq_number u16 request: the client's number; reply: request's + 1
2      session    u8  session id
3      opcode     u8  request opcode, or ACK (128) / NAK (129) in replies
4      size       u8  bytes used in ``data``
5      req_opcode u8  replies: the opcode answered
6      burst_complete u8 1 on the last reply of a BurstReadFile burst
7      padding    u8
8      offset     u32 file offset of ``data``
12     data       239 bytes: path, file data, or the NAK error code (+ errno)
====== ============== ==============================================================

pymavlink packs and parses the message around it (``file_transfer_protocol_send``); the
payload inside is a byte array pymavlink knows nothing about, hence this module.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

PAYLOAD_LEN = 251
HEADER = struct.Struct("<HBBBBBBI")
HEADER_LEN = HEADER.size  # 12
DATA_LEN = PAYLOAD_LEN - HEADER_LEN  # 239

# MAV_FTP_OPCODE (common.xml), from pymavlink's generated dialect
OP_NONE = _mavlink.MAV_FTP_OPCODE_NONE
OP_TERMINATE_SESSION = _mavlink.MAV_FTP_OPCODE_TERMINATESESSION
OP_RESET_SESSIONS = _mavlink.MAV_FTP_OPCODE_RESETSESSION
OP_LIST_DIRECTORY = _mavlink.MAV_FTP_OPCODE_LISTDIRECTORY
OP_OPEN_FILE_RO = _mavlink.MAV_FTP_OPCODE_OPENFILERO
OP_READ_FILE = _mavlink.MAV_FTP_OPCODE_READFILE
OP_CREATE_FILE = _mavlink.MAV_FTP_OPCODE_CREATEFILE
OP_WRITE_FILE = _mavlink.MAV_FTP_OPCODE_WRITEFILE
OP_REMOVE_FILE = _mavlink.MAV_FTP_OPCODE_REMOVEFILE
OP_CREATE_DIRECTORY = _mavlink.MAV_FTP_OPCODE_CREATEDIRECTORY
OP_REMOVE_DIRECTORY = _mavlink.MAV_FTP_OPCODE_REMOVEDIRECTORY
OP_OPEN_FILE_WO = _mavlink.MAV_FTP_OPCODE_OPENFILEWO
OP_TRUNCATE_FILE = _mavlink.MAV_FTP_OPCODE_TRUNCATEFILE
OP_RENAME = _mavlink.MAV_FTP_OPCODE_RENAME
OP_CALC_FILE_CRC32 = _mavlink.MAV_FTP_OPCODE_CALCFILECRC
OP_BURST_READ_FILE = _mavlink.MAV_FTP_OPCODE_BURSTREADFILE
OP_ACK = _mavlink.MAV_FTP_OPCODE_ACK
OP_NAK = _mavlink.MAV_FTP_OPCODE_NAK

OP_NAMES = {
    OP_NONE: "None", OP_TERMINATE_SESSION: "TerminateSession",
    OP_RESET_SESSIONS: "ResetSessions", OP_LIST_DIRECTORY: "ListDirectory",
    OP_OPEN_FILE_RO: "OpenFileRO", OP_READ_FILE: "ReadFile", OP_CREATE_FILE: "CreateFile",
    OP_WRITE_FILE: "WriteFile", OP_REMOVE_FILE: "RemoveFile",
    OP_CREATE_DIRECTORY: "CreateDirectory", OP_REMOVE_DIRECTORY: "RemoveDirectory",
    OP_OPEN_FILE_WO: "OpenFileWO", OP_TRUNCATE_FILE: "TruncateFile", OP_RENAME: "Rename",
    OP_CALC_FILE_CRC32: "CalcFileCRC32", OP_BURST_READ_FILE: "BurstReadFile",
    OP_ACK: "ACK", OP_NAK: "NAK",
}

# MAV_FTP_ERR: data[0] of a NAK (FailErrno adds the errno in data[1])
ERR_NONE = _mavlink.MAV_FTP_ERR_NONE
ERR_FAIL = _mavlink.MAV_FTP_ERR_FAIL
ERR_FAIL_ERRNO = _mavlink.MAV_FTP_ERR_FAILERRNO
ERR_INVALID_DATA_SIZE = _mavlink.MAV_FTP_ERR_INVALIDDATASIZE
ERR_INVALID_SESSION = _mavlink.MAV_FTP_ERR_INVALIDSESSION
ERR_NO_SESSIONS_AVAILABLE = _mavlink.MAV_FTP_ERR_NOSESSIONSAVAILABLE
ERR_EOF = _mavlink.MAV_FTP_ERR_EOF
ERR_UNKNOWN_COMMAND = _mavlink.MAV_FTP_ERR_UNKNOWNCOMMAND
ERR_FILE_EXISTS = _mavlink.MAV_FTP_ERR_FILEEXISTS
ERR_FILE_PROTECTED = _mavlink.MAV_FTP_ERR_FILEPROTECTED
ERR_FILE_NOT_FOUND = _mavlink.MAV_FTP_ERR_FILENOTFOUND

ERR_SENTENCES = {
    ERR_NONE: "no error given",
    ERR_FAIL: "the operation failed",
    ERR_FAIL_ERRNO: "the operation failed with a file-system error",
    ERR_INVALID_DATA_SIZE: "the request's data size was invalid",
    ERR_INVALID_SESSION: "the session is not open (invalid session)",
    ERR_NO_SESSIONS_AVAILABLE: "all of its FTP sessions are in use",
    ERR_EOF: "end of file",
    ERR_UNKNOWN_COMMAND: "it does not know the command",
    ERR_FILE_EXISTS: "the file exists",
    ERR_FILE_PROTECTED: "the file is write-protected",
    ERR_FILE_NOT_FOUND: "no such file",
}


class FtpError(Exception):
    """An FTP operation failed (the client's verdict); the message is one sentence, with
    the NAK's error code and errno when the vehicle gave them."""

    def __init__(self, text: str, nak: int | None = None, errno: int | None = None):
        super().__init__(text)
        self.nak = nak
        self.errno = errno


class FtpFormatError(ValueError):
    """A payload that is not a FILE_TRANSFER_PROTOCOL payload (wrong length, bad size)."""


@dataclass(frozen=True)
class Payload:
    """One FILE_TRANSFER_PROTOCOL payload, decoded. ``data`` holds ``size`` bytes."""

    seq: int
    session: int
    opcode: int
    size: int = 0
    req_opcode: int = 0
    burst_complete: int = 0
    offset: int = 0
    data: bytes = b""

    def pack(self) -> bytes:
        """The 251 payload bytes (data zero-padded; MAVLink 2 trims the zeros on air)."""
        if len(self.data) > DATA_LEN:
            raise FtpFormatError(f"FTP data of {len(self.data)} bytes > {DATA_LEN}")
        hdr = HEADER.pack(self.seq & 0xFFFF, self.session & 0xFF, self.opcode & 0xFF,
                          self.size & 0xFF, self.req_opcode & 0xFF, 1 if self.burst_complete else 0,
                          0, self.offset & 0xFFFFFFFF)
        return hdr + self.data + bytes(DATA_LEN - len(self.data))

    @classmethod
    def unpack(cls, raw) -> Payload:
        """Decode; FtpFormatError for anything but 251 bytes with ``size`` <= 239."""
        raw = bytes(raw)
        if len(raw) != PAYLOAD_LEN:
            raise FtpFormatError(f"FTP payload of {len(raw)} bytes (expected {PAYLOAD_LEN})")
        seq, session, opcode, size, req, burst, _pad, offset = HEADER.unpack_from(raw)
        if size > DATA_LEN:
            raise FtpFormatError(f"FTP payload declares {size} data bytes (at most {DATA_LEN})")
        return cls(seq, session, opcode, size, req, burst, offset,
                   raw[HEADER_LEN:HEADER_LEN + size])

    @property
    def nak_code(self) -> int | None:
        """The MAV_FTP_ERR of a NAK (None for anything else)."""
        if self.opcode != OP_NAK:
            return None
        return self.data[0] if self.data else ERR_NONE

    def describe(self) -> str:
        name = OP_NAMES.get(self.opcode, f"opcode {self.opcode}")
        if self.opcode in (OP_ACK, OP_NAK):
            name += " to " + OP_NAMES.get(self.req_opcode, f"opcode {self.req_opcode}")
        return f"{name} seq {self.seq} session {self.session} offset {self.offset} size {self.size}"


def nak_sentence(code: int | None, errno: int | None = None) -> str:
    """A plain sentence for a NAK's error code."""
    if code is None:
        return "no error code"
    text = ERR_SENTENCES.get(code, f"unknown FTP error code {code}")
    if code == ERR_FAIL_ERRNO and errno:
        text += f" (errno {errno})"
    return text


def request(seq: int, session: int, opcode: int, *, offset: int = 0, data: bytes = b"",
            size: int | None = None) -> Payload:
    """A client request (``size`` defaults to len(data))."""
    return Payload(seq & 0xFFFF, session, opcode, len(data) if size is None else size, 0, 0,
                   offset, data)


def path_data(path: str) -> bytes:
    """A path as request data: ASCII/UTF-8 bytes, no terminator (``size`` = its length)."""
    b = path.encode("utf-8")
    if not b or len(b) > DATA_LEN - 1:
        raise FtpFormatError(f"FTP path of {len(b)} bytes (1..{DATA_LEN - 1})")
    return b
