"""Drawing images into terminal cells: ASCII that keeps coloured obstacles apart from the ground,
and crosshair outlines that contrast with what is under them."""
import cv2
import numpy as np

from chungus_bullet.hil.termimage import LABEL_COLOURS, OUTLINE, OUTLINE_LIGHT, Crosshair, ascii_chars, outline_for, render_cells


def test_ascii_tells_a_brown_box_and_a_red_barrel_from_a_grey_road_of_their_brightness():
    img = np.full((120, 200, 3), 100, np.uint8)                       # grey road
    cv2.rectangle(img, (20, 30), (70, 90), (139, 90, 43), -1)         # brown box, luminance ~99
    cv2.circle(img, (140, 60), 25, (200, 30, 30), -1)                 # red barrel, luminance ~81
    ch = ascii_chars(img, 60, 20)
    road, box, barrel = ch[2, 30], ch[10, 13], ch[10, 42]
    assert road not in "RYGCBM" and box == "Y" and barrel == "R"
    grey = np.full((120, 200, 3), 128, np.uint8)                      # a grey box on grey: its edges
    cv2.rectangle(grey, (60, 30), (140, 90), (80, 80, 80), -1)
    g = ascii_chars(grey, 60, 20)
    assert set(g[8:14, 17]) == {"|"} and set(g[5, 25:35]) == {"_"}
    assert "|" not in set(g[0]) and "_" not in set(g[:, 0])           # flat ground: no strokes
    assert ascii_chars(img, 2, 2).shape == (2, 2)                     # too small for edges: still drawn


def test_a_crosshair_outline_contrasts_with_the_ground_and_with_its_own_colour():
    light, dark = np.full((40, 40, 3), 220, np.uint8), np.full((40, 40, 3), 30, np.uint8)
    red = np.zeros((40, 40, 3), np.uint8)
    red[...] = (200, 45, 40)                                          # a red curb
    assert outline_for(light, 20, 20, 5, LABEL_COLOURS["less"]) == OUTLINE
    assert outline_for(dark, 20, 20, 5, LABEL_COLOURS["less"]) == OUTLINE_LIGHT
    assert outline_for(red, 20, 20, 5, LABEL_COLOURS["less"]) == OUTLINE_LIGHT
    bright_red = np.full((40, 40, 3), (255, 60, 60), np.uint8)      # light, but the arms' own colour
    assert outline_for(bright_red, 20, 20, 5, LABEL_COLOURS["less"]) == OUTLINE_LIGHT
    grid = render_cells(np.ascontiguousarray(np.repeat(np.repeat(red, 4, 0), 4, 1)), 80, 40, "truecolor",
                        [Crosshair(80, 80, "less", 1)])
    cells = np.concatenate([grid.fg, grid.bg]).reshape(-1, 3)
    assert (cells == OUTLINE_LIGHT).all(axis=1).any()                 # a white ring around the red arms
