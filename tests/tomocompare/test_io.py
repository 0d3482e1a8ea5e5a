"""Volume files: calibration round trips (ImageJ metadata as Fiji reads it), formats, bad input."""

import json

import numpy as np
import pytest
import tifffile

from analysis import CalibrationError, InputError, Volume
from tomocompare.io import read_volume, write_volume, write_vti


@pytest.fixture
def vol(rng):
    return Volume((rng.random((6, 7, 8)) * 1000).astype(np.uint16), (0.5, 0.25, 0.125), (1.0, 2.0, 3.0),
                  kind="grayscale")


@pytest.mark.parametrize("name", ["v.tif", "v.h5", "v.h5:/group/data", "v.zarr"])
def test_round_trip_keeps_values_and_calibration(tmp_path, vol, name):
    path = f"{tmp_path}/{name}"
    write_volume(vol, path)
    back = read_volume(path)
    np.testing.assert_array_equal(np.asarray(back.data), vol.data)
    assert back.voxel_size_um == pytest.approx(vol.voxel_size_um)
    assert back.origin_um == pytest.approx(vol.origin_um)
    assert back.data.dtype == np.uint16


def test_tiff_is_an_imagej_hyperstack_in_microns(tmp_path, vol):
    write_volume(vol, tmp_path / "v.tif")
    with tifffile.TiffFile(tmp_path / "v.tif") as tf:
        assert tf.is_imagej
        ij = tf.imagej_metadata
        assert ij["unit"] == "micron" and ij["spacing"] == pytest.approx(0.5) and ij["slices"] == 6
        xres = tf.pages[0].tags["XResolution"].value
        assert xres[1] / xres[0] == pytest.approx(0.125)  # pixels per µm → µm per pixel
        assert json.loads(ij["Info"])["kind"] == "grayscale"


def test_foreign_imagej_tiff_in_nanometres(tmp_path):
    data = np.zeros((3, 4, 5), np.uint8)
    tifffile.imwrite(tmp_path / "nm.tif", data, imagej=True, resolution=(1 / 50.0, 1 / 50.0),
                     metadata={"spacing": 100.0, "unit": "nm"})
    v = read_volume(tmp_path / "nm.tif")
    assert v.voxel_size_um == pytest.approx((0.1, 0.05, 0.05))


def test_missing_calibration_needs_voxel_size(tmp_path):
    tifffile.imwrite(tmp_path / "raw.tif", np.zeros((3, 4, 5), np.uint8), photometric="minisblack")
    with pytest.raises(CalibrationError, match="--voxel-size"):
        read_volume(tmp_path / "raw.tif")
    assert read_volume(tmp_path / "raw.tif", voxel_size=0.2).voxel_size_um == (0.2, 0.2, 0.2)
    with pytest.raises(CalibrationError, match="positive"):
        read_volume(tmp_path / "raw.tif", voxel_size=0)


def test_bad_stacks(tmp_path, vol):
    tifffile.imwrite(tmp_path / "flat.tif", np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match="2D image"):
        read_volume(tmp_path / "flat.tif", voxel_size=1)
    tifffile.imwrite(tmp_path / "rgb.tif", np.zeros((3, 4, 5, 3), np.uint8), photometric="rgb")
    with pytest.raises(InputError, match="RGB"):
        read_volume(tmp_path / "rgb.tif", voxel_size=1)
    write_volume(vol, tmp_path / "v.tif")
    raw = (tmp_path / "v.tif").read_bytes()
    (tmp_path / "cut.tif").write_bytes(raw[: len(raw) // 3])
    with pytest.raises(InputError, match="cut.tif"):
        read_volume(tmp_path / "cut.tif")
    (tmp_path / "junk.tif").write_bytes(b"not a tiff at all")
    with pytest.raises(InputError, match="cannot read TIFF"):
        read_volume(tmp_path / "junk.tif")
    (tmp_path / "v.tif.bak").write_bytes(raw)
    with pytest.raises(InputError, match="unknown volume format"):
        read_volume(tmp_path / "v.tif.bak")


def test_slice_folder(tmp_path, vol):
    folder = tmp_path / "slices"
    folder.mkdir()
    for k, img in enumerate(vol.data):
        tifffile.imwrite(folder / f"s{k:03d}.tif", img, imagej=True, resolution=(8.0, 4.0),
                         metadata={"unit": "um", "spacing": 0.5})
    v = read_volume(folder)
    np.testing.assert_array_equal(v.data, vol.data)
    assert v.voxel_size_um == pytest.approx((0.5, 0.25, 0.125))


def test_lazy_hdf5_is_dask(tmp_path, vol):
    write_volume(vol, tmp_path / "v.h5")
    v = read_volume(tmp_path / "v.h5", lazy=True)
    assert hasattr(v.data, "compute")
    np.testing.assert_array_equal(v.data.compute(), vol.data)


def test_labels_beyond_16_bit_survive_tiff(tmp_path):
    labels = np.arange(2 * 3 * 4, dtype=np.uint32).reshape(2, 3, 4) * 10000
    write_volume(Volume(labels, 1.0, kind="labels"), tmp_path / "l.tif")
    back = read_volume(tmp_path / "l.tif")
    np.testing.assert_array_equal(np.asarray(back.data).astype(np.uint32), labels)
    assert back.kind == "labels"


def test_vti_export_for_paraview(tmp_path, vol):
    import pyvista as pv

    write_vti(vol, tmp_path / "v.vti")
    grid = pv.read(tmp_path / "v.vti")
    assert grid.dimensions == (8, 7, 6)  # one point per voxel centre: ParaView's Contour works on it
    assert grid.spacing == pytest.approx((0.125, 0.25, 0.5))
    assert grid.origin == pytest.approx((3.0 + 0.0625, 2.0 + 0.125, 1.0 + 0.25))  # the first voxel's centre
    assert list(grid.point_data) == ["grey_value"] and not grid.cell_data
    assert grid.field_data["length_unit"][0] == "um" and grid.field_data["kind"][0] == "grayscale"
    # x varies fastest: value at (z=0, y=0, x=1) is the second point
    assert grid.point_data["grey_value"][1] == vol.data[0, 0, 1]


def test_tiff_origin_is_imagejs(tmp_path, vol):
    # ImageJ: x_um = (i − xorigin) · pixelWidth, so voxel 0 at x0 = 3 µm (0.125 µm voxels) is xorigin −24
    write_volume(vol, tmp_path / "v.tif")
    with tifffile.TiffFile(tmp_path / "v.tif") as tf:
        ij = tf.imagej_metadata
    assert (ij["xorigin"], ij["yorigin"], ij["zorigin"]) == pytest.approx((-24.0, -8.0, -2.0))
    # a Fiji-written stack has no Info of ours: the origin comes from ImageJ's keys
    tifffile.imwrite(tmp_path / "fiji.tif", np.asarray(vol.data), imagej=True, resolution=(8.0, 4.0),
                     metadata={"spacing": 0.5, "unit": "micron", "axes": "ZYX", "xorigin": -24, "yorigin": -8,
                               "zorigin": -2})
    assert read_volume(tmp_path / "fiji.tif").origin_um == pytest.approx((1.0, 2.0, 3.0))


def test_binary_masks_are_written_0_255_and_0_1_masks_still_read(tmp_path):
    import h5py

    from tomocompare.profile import measure

    mask = np.zeros((4, 5, 6), np.uint8)
    mask[:, :, 2:4] = 1
    old = Volume(mask, 1.0, kind="binary")
    for name in ("m.tif", "m.h5", "m.vti"):
        write_volume(old, tmp_path / name)
    with tifffile.TiffFile(tmp_path / "m.tif") as tf:
        assert set(np.unique(tf.asarray())) == {0, 255}
    with h5py.File(tmp_path / "m.h5", "r") as h:
        assert set(np.unique(h["volume"][()])) == {0, 255}
    ref = measure(old, bins=6, wavelength=6.0, percolation=False, orientation=False).profile["density"]
    for back in (read_volume(tmp_path / "m.tif"), read_volume(tmp_path / "m.h5")):
        assert back.kind == "binary"
        dens = measure(back, bins=6, wavelength=6.0, percolation=False, orientation=False).profile["density"]
        np.testing.assert_array_equal(dens, ref)


def test_label_tiffs_carry_a_glasbey_like_lut(tmp_path):
    from tomocompare.io import label_lut

    labels = np.arange(60, dtype=np.uint16).reshape(3, 4, 5)
    write_volume(Volume(labels, 1.0, kind="labels"), tmp_path / "l.tif")
    with tifffile.TiffFile(tmp_path / "l.tif") as tf:
        lut = np.asarray(tf.imagej_metadata["LUTs"]).reshape(-1, 3, 256)[0]
    np.testing.assert_array_equal(lut, label_lut())
    assert lut.shape == (3, 256) and (lut[:, 0] == 0).all()
    colours = {tuple(c) for c in lut[:, 1:].T}
    assert len(colours) == 255  # every label its own colour
    assert np.abs(np.diff(lut[:, 1:].astype(int), axis=1)).sum(axis=0).min() > 60  # neighbours differ


def test_hdf5_attributes_are_numbers_and_old_string_origins_read(tmp_path, vol):
    import h5py

    write_volume(vol, tmp_path / "v.h5")
    with h5py.File(tmp_path / "v.h5", "a") as h:
        a = h["volume"].attrs
        np.testing.assert_array_equal(a["origin_um"], [1.0, 2.0, 3.0])
        assert a["origin_um"].dtype == np.float64 and a["unit"] == "µm"
        a["origin_um"] = json.dumps([4.0, 5.0, 6.0])  # as files written before
    assert read_volume(tmp_path / "v.h5").origin_um == pytest.approx((4.0, 5.0, 6.0))


def test_zarr_with_a_key_round_trips_beside_other_arrays_and_compresses(tmp_path, vol):
    """``store.zarr:/name`` writes the array at that name (issue 16, bug 3: it went to the root)."""
    import zarr

    store = tmp_path / "s.zarr"
    write_volume(vol, f"{store}:/raw")
    twice = vol.with_data((np.asarray(vol.data) // 2).astype(np.uint16))
    write_volume(twice, f"{store}:/group/half", compression="zstd")
    root = zarr.open(str(store), mode="r")
    assert not hasattr(root, "shape")  # a group, not a root array
    np.testing.assert_array_equal(root["raw"][...], vol.data)
    for key, ref in (("/raw", vol), ("group/half", twice)):
        back = read_volume(f"{store}:{key}")
        np.testing.assert_array_equal(np.asarray(back.data), ref.data)
        assert back.voxel_size_um == pytest.approx(vol.voxel_size_um)
        assert back.origin_um == pytest.approx(vol.origin_um)
    assert root["raw"].compressors == ()  # None: uncompressed, as TIFF and HDF5
    assert type(root["group/half"].compressors[0]).__name__ == "ZstdCodec"
    with pytest.raises(InputError, match="no array 'nothing'"):
        read_volume(f"{store}:/nothing")
    with pytest.raises(InputError, match="name the array"):
        read_volume(store)
    with pytest.raises(InputError, match="unknown zarr compression"):
        write_volume(vol, tmp_path / "c.zarr", compression="lzma")
