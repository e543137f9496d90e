import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.labels import PairLabel, read_csv, relation_from_values, write_csv


def test_relation_from_values_equal_within_tolerance():
    assert relation_from_values(0.5, 0.55) == 0
    assert relation_from_values(0.5, 0.7) == 1
    assert relation_from_values(0.9, 0.2) == -1


def test_relation_tolerance_is_inclusive_for_float32_maps():
    import numpy as np
    # ground-truth maps are float32: 1.0 - float32(0.9) = 0.10000002, still "within 0.1"
    assert relation_from_values(np.float32(1.0), np.float32(0.9)) == 0
    assert relation_from_values(np.float32(0.9), np.float32(1.0)) == 0
    assert relation_from_values(np.float32(1.0), np.float32(0.89)) == -1
    assert relation_from_values(np.float32(0.6), np.float32(0.9)) == 1


def test_csv_roundtrip_intra_and_cross(tmp_path):
    labels = [
        PairLabel("a.png", 10, 20, "a.png", 30, 40, 1),
        PairLabel("a.png", 11, 21, "a.png", 31, 41, 0),
        PairLabel("b.png", 5, 6, "a.png", 7, 8, -1),
    ]
    path = write_csv(labels, tmp_path / "labels.csv", sizes={"a.png": (64, 48), "b.png": (1920, 1080)})
    text = path.read_text().splitlines()
    assert text[0] == "imageA,imageB,width,height,labels,widthB,heightB"
    assert "(0,10,20,0,30,40,1);(0,11,21,0,31,41,0)" in text[1] and text[1].endswith(",64,48")
    assert text[2].startswith("b.png,a.png,1920,1080,") and text[2].endswith('"(0,5,6,1,7,8,-1)",64,48')
    assert read_csv(path) == labels
    # the reference's five columns alone read the same
    five = tmp_path / "five.csv"
    five.write_text("\n".join(",".join(r.rsplit(",", 2)[0:1]) for r in text) + "\n")
    assert read_csv(five) == labels


def test_bad_label_value_and_bad_csv(tmp_path):
    with pytest.raises(ValueError):
        PairLabel("a", 0, 0, "a", 1, 1, 2)
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n")
    with pytest.raises(UserError):
        read_csv(bad)
