"""What Cyclone DDS's own discovery sees: the DCPSPublication and DCPSSubscription builtin
topics read straight from libddsc (the one the cyclonedds package ships) through ctypes.
The Python binding's builtin-topic readers crash in cyclonedds 11.0.1 on every sample, so this
reads `dds_builtintopic_endpoint_t` itself (layout from Cyclone's public `dds.h`)."""

import ctypes
import glob
import os

import cyclonedds

_PSEUDO = 0x7FFF0000
DCPS_PUBLICATION, DCPS_SUBSCRIPTION = _PSEUDO + 3, _PSEUDO + 4


class _Guid(ctypes.Structure):
    _fields_ = [("v", ctypes.c_uint8 * 16)]


class _Endpoint(ctypes.Structure):
    """dds_builtintopic_endpoint_t"""
    _fields_ = [("key", _Guid), ("participant_key", _Guid), ("participant_instance_handle", ctypes.c_uint64),
                ("topic_name", ctypes.c_char_p), ("type_name", ctypes.c_char_p), ("qos", ctypes.c_void_p)]


class _SampleInfo(ctypes.Structure):
    """dds_sample_info_t"""
    _fields_ = [("sample_state", ctypes.c_int), ("view_state", ctypes.c_int), ("instance_state", ctypes.c_int),
                ("valid_data", ctypes.c_bool), ("source_timestamp", ctypes.c_int64),
                ("instance_handle", ctypes.c_uint64), ("publication_handle", ctypes.c_uint64),
                ("disposed_generation_count", ctypes.c_uint32), ("no_writers_generation_count", ctypes.c_uint32),
                ("sample_rank", ctypes.c_uint32), ("generation_rank", ctypes.c_uint32),
                ("absolute_generation_rank", ctypes.c_uint32)]


def _lib():
    libs = glob.glob(os.path.join(os.path.dirname(cyclonedds.__file__), os.pardir, "cyclonedds.libs", "libddsc*"))
    lib = ctypes.CDLL(libs[0]) if libs else ctypes.CDLL("libddsc.so")
    lib.dds_create_participant.restype = ctypes.c_int32
    lib.dds_create_participant.argtypes = [ctypes.c_uint32, ctypes.c_void_p, ctypes.c_void_p]
    lib.dds_create_reader.restype = ctypes.c_int32
    lib.dds_create_reader.argtypes = [ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p, ctypes.c_void_p]
    lib.dds_take.restype = ctypes.c_int32
    lib.dds_take.argtypes = [ctypes.c_int32, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(_SampleInfo),
                             ctypes.c_size_t, ctypes.c_uint32]
    lib.dds_return_loan.restype = ctypes.c_int32
    lib.dds_return_loan.argtypes = [ctypes.c_int32, ctypes.POINTER(ctypes.c_void_p), ctypes.c_int32]
    lib.dds_delete.argtypes = [ctypes.c_int32]
    return lib


class Discovery:
    """A Cyclone participant on `domain` with readers of the two endpoint builtin topics."""

    def __init__(self, domain):
        self.lib = _lib()
        self.pp = self.lib.dds_create_participant(domain, None, None)
        assert self.pp > 0, f"dds_create_participant: {self.pp}"
        self.readers = {}
        for kind, topic in (("writer", DCPS_PUBLICATION), ("reader", DCPS_SUBSCRIPTION)):
            r = self.lib.dds_create_reader(self.pp, topic, None, None)
            assert r > 0, f"dds_create_reader: {r}"
            self.readers[kind] = r
        self.endpoints = set()  # (kind, topic, type, endpoint guid)

    def poll(self):
        """Takes what discovery has seen since the last call; returns all endpoints so far."""
        for kind, r in self.readers.items():
            while True:
                buf = (ctypes.c_void_p * 1)(None)  # NULL: loan the sample
                info = (_SampleInfo * 1)()
                n = self.lib.dds_take(r, buf, info, 1, 1)
                assert n >= 0, f"dds_take: {n}"
                if n == 0:
                    break
                if info[0].valid_data:
                    e = ctypes.cast(buf[0], ctypes.POINTER(_Endpoint)).contents
                    self.endpoints.add((kind, e.topic_name.decode(), e.type_name.decode(), bytes(e.key.v)))
                self.lib.dds_return_loan(r, buf, n)
        return self.endpoints

    def close(self):
        self.lib.dds_delete(self.pp)
