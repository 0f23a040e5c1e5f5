#!/usr/bin/python3
"""Writes small seed inputs for the libFuzzer targets into <out>/<target>/ (tifffile and h5py make the binary ones).
Usage: /usr/bin/python3 tests/fuzz/make_seeds.py build-io-fuzz/seeds"""
import json, os, sys

import h5py
import numpy as np
import tifffile

out = sys.argv[1]
for t in ("raw_json", "tiff", "hdf5", "nikon"):
    os.makedirs(os.path.join(out, t), exist_ok=True)


def put(target, name, data):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(out, target, name), mode) as f:
        f.write(data)


# raw + sidecar: the fuzz target's data file has 96 bytes.
for i, side in enumerate([
        {"shape": [2, 3, 4], "dtype": "uint32", "voxel_size_mm": 0.08},
        {"shape": [4, 4, 6], "dtype": "uint8", "voxel_size_mm": [0.1, 0.2, 0.3], "byte_order": "big"},
        {"shape": [1, 6, 8], "dtype": "u16", "byte_order": "little", "header_bytes": 0},
        {"shape": [2, 3, 4], "dtype": "float32"},
        {"shape": [1, 1, 80], "dtype": "uint8", "header_bytes": 16},
        {"shape": [3, 4, 5], "dtype": "int16"}]):
    put("raw_json", "side%d.json" % i, json.dumps(side))

rng = np.random.default_rng(1)
a = rng.integers(0, 65535, (3, 20, 30)).astype(np.uint16)
tiffs = {
    "u8_strips.tif": dict(data=a.astype(np.uint8)[:2, :4, :6]),
    "u16_tiled.tif": dict(data=a[:2], tile=(16, 16)),
    "f32_big.tif": dict(data=a[:2, :5, :7].astype(np.float32), bigtiff=True),
    "u16_zlib_pred.tif": dict(data=a[:2, :6, :8], compression="zlib", predictor=True, rowsperstrip=2),
    "u32_be.tif": dict(data=a[:2, :3, :5].astype(np.uint32), byteorder=">"),
    "u8_zlib_tiled_be.tif": dict(data=a[:1].astype(np.uint8), tile=(16, 16), compression="zlib", byteorder=">"),
    "single.tif": dict(data=a[0, :4, :5]),
}
for name, kw in tiffs.items():
    tifffile.imwrite(os.path.join(out, "tiff", name), photometric="minisblack", **kw)

h5 = os.path.join(out, "hdf5")
with h5py.File(os.path.join(h5, "u16.h5"), "w", libver="earliest") as f:
    f["volume"] = a[:2, :3, :4]
    f["volume"].attrs["voxel_size_mm"] = [0.1, 0.2, 0.3]
with h5py.File(os.path.join(h5, "u8_gzip.h5"), "w") as f:
    f.create_dataset("volume", data=a[:2, :8, :8].astype(np.uint8), chunks=(1, 4, 4), compression="gzip", shuffle=True)
with h5py.File(os.path.join(h5, "f32_be.h5"), "w") as f:
    f["volume"] = a[:1, :3, :3].astype(">f4")
    f["volume"].attrs["voxel_size_mm"] = np.float32(0.05)
with h5py.File(os.path.join(h5, "groups.h5"), "w") as f:
    f.create_group("scan")["volume"] = a[:1, :2, :2]
    f["volume"] = a[:2, :2, :2].astype(np.uint32)

# Nikon: the fuzz target's .vol has 240 bytes.
put("nikon", "u8.xtekVolume", "[XTekCT]\r\nVoxelsX=4\r\nVoxelsY=6\r\nVoxelsZ=10\r\nVoxelSizeX=0.03\r\nVoxelSizeY=0.03\r\n"
    "VoxelSizeZ=0.05\r\nUnits=mm\r\n[CTPro]\r\nScaling_DataTypeVolume=UnsignedChar\r\n")
put("nikon", "u16.xtekVolume", "[XTekCT]\nVoxelsX=2\nVoxelsY=6\nVoxelsZ=10\nVoxelSizeX=1\nBitsPerVoxel=16\n")
put("nikon", "f32.xtekVolume", "[XTekCT]\nVoxelsX=3\nVoxelsY=4\nVoxelsZ=5\n[CTPro]\nScaling_DataTypeVolume=Float\n")
put("nikon", "infer.xtekVolume", "[XTekCT]\nVoxelsX=5\nVoxelsY=6\nVoxelsZ=2\n")
put("nikon", "u16.vgi", "{volume1}\n[representation]\nsize = 2 6 10\ndatatype = unsigned integer\nbitsperelement = 16\n"
    "[file1]\nSkipHeader = 0\nFileFormat = raw\nSize = 2 6 10\nName = n.vol\nDatatype = unsigned integer\n"
    "BitsPerElement = 16\n{volumeprimitive12}\n[geometry]\nresolution = 0.1 0.1 0.2\nunit = mm\n")
put("nikon", "f32_skip.vgi", "{volume1}\n[file1]\nSkipHeader = 40\nSize = 5 5 2\nName = n.vol\nDatatype = float\n"
    "BitsPerElement = 32\nEndian = little\n[geometry]\nresolution = 50\nunit = um\n")
print("seeds in", out)
