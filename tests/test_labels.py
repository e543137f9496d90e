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


def test_reads_a_hand_written_w_rizz_row_with_image_b_first(tmp_path):
    """W-RIZZ rows name each pixel's image: i = 0 is imageA, 1 is imageB, either one first."""
    path = tmp_path / "wrizz.csv"
    path.write_text("imageA,imageB,width,height,labels\n"
                    'left.png,right.png,424,240,"(1,5,6,0,7,8,1);( 0 , 9 ,10, 1,11,12,-1);(1,1,2,1,3,4,0)"\n'
                    "\n"
                    "solo.png,solo.png,424,240,\"(0,20,30,0,40,50,-1)\"\n")
    assert read_csv(path) == [
        PairLabel("right.png", 5, 6, "left.png", 7, 8, 1),
        PairLabel("left.png", 9, 10, "right.png", 11, 12, -1),
        PairLabel("right.png", 1, 2, "right.png", 3, 4, 0),
        PairLabel("solo.png", 20, 30, "solo.png", 40, 50, -1),
    ]


def test_short_rows_and_missing_files_are_user_errors(tmp_path):
    short = tmp_path / "short.csv"
    short.write_text("imageA,imageB,width,height,labels\na.png,b.png,424,240\n")
    with pytest.raises(UserError, match=":2: expected 5 columns, got 4"):
        read_csv(short)
    with pytest.raises(UserError, match="no such label file"):
        read_csv(tmp_path / "absent.csv")


def test_written_rows_carry_each_image_size(tmp_path):
    labels = [PairLabel("a.png", 1, 2, "b.png", 3, 4, 1)]
    text = write_csv(labels, tmp_path / "l.csv", sizes={"a.png": (640, 480)}).read_text().splitlines()
    # a cross-image row carries image B's size too (widthB, heightB after the reference's five columns)
    assert text[1] == "a.png,b.png,640,480,\"(0,1,2,1,3,4,1)\",424,240"
    text = write_csv(labels, tmp_path / "m.csv", sizes={"b.png": (800, 600)}).read_text().splitlines()
    assert text[1] == "a.png,b.png,424,240,\"(0,1,2,1,3,4,1)\",800,600"


def test_a_label_is_an_immutable_value():
    import dataclasses
    a, b = PairLabel("a.png", 1, 2, "b.png", 3, 4, -1), PairLabel("a.png", 1, 2, "b.png", 3, 4, -1)
    assert a == b and len({a, b}) == 1 and not a.intra and PairLabel("a", 0, 0, "a", 1, 1, 0).intra
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.t = 1
