"""Landmark suggestions from the marker names of common marker sets."""

from __future__ import annotations

from hns_core.markers import pelvis_markers, suggest_landmarks

# Vicon Plug-in Gait full-body marker names (head band, trunk, one arm each side, pelvis, left leg)
PIG = ["LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK", "LSHO", "LELB", "LWRA", "LWRB", "LFIN",
       "RSHO", "RELB", "RWRA", "RWRB", "RFIN", "LASI", "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK",
       "LHEE", "LTOE"]


def test_plug_in_gait_has_no_head_joint() -> None:
    assert suggest_landmarks(PIG) is None   # no tragus or ear marker: nothing at the head-neck joint


def test_plug_in_gait_with_tragi() -> None:
    s = suggest_landmarks([*PIG, "LTRAG", "RTRAG"])
    assert s["landmarks"] == {"base": ["LASI", "RASI", "LPSI", "RPSI"], "c7": "C7", "head_joint": ["LTRAG", "RTRAG"],
                              "vertex": ["LFHD", "RFHD", "LBHD", "RBHD"]}
    assert "offset" in s["why"]["vertex"] and set(s["why"]) == set(s["landmarks"])


def test_plug_in_gait_with_sacrum_and_subject_prefix() -> None:
    names = [f"Ann:{n}" for n in PIG if n not in ("LPSI", "RPSI")] + ["Ann:SACR", "Ann:LEAR", "Ann:REAR",
                                                                      "Ann:VERTEX"]
    s = suggest_landmarks(names)
    assert s["landmarks"] == {"base": ["Ann:LASI", "Ann:RASI", "Ann:SACR"], "c7": "Ann:C7",
                              "head_joint": ["Ann:LEAR", "Ann:REAR"], "vertex": "Ann:VERTEX"}


def test_opensim_and_qualisys_spellings() -> None:
    # dotted OpenSim-style names (R.ASIS, L.ASIS, V.Sacral and Top.Head are those of OpenSim's gait2354 example
    # data; the tragi are added) and the underscore style of Qualisys / Visual3D marker sets (L_IAS, CV7)
    opensim = ["R.ASIS", "L.ASIS", "V.Sacral", "C7", "R.Tragus", "L.Tragus", "Top.Head", "R.Acromium"]
    assert suggest_landmarks(opensim)["landmarks"] == {"base": ["L.ASIS", "R.ASIS", "V.Sacral"], "c7": "C7",
                                                       "head_joint": ["L.Tragus", "R.Tragus"], "vertex": "Top.Head"}
    qualisys = ["L_IAS", "R_IAS", "L_IPS", "R_IPS", "CV7", "TV10", "L_Ear", "R_Ear", "Head_Top"]
    assert suggest_landmarks(qualisys)["landmarks"] == {"base": ["L_IAS", "R_IAS", "L_IPS", "R_IPS"], "c7": "CV7",
                                                        "head_joint": ["L_Ear", "R_Ear"], "vertex": "Head_Top"}


def test_ambiguity_gives_none() -> None:
    base = ["LASI", "RASI", "LPSI", "RPSI", "LTRAG", "RTRAG", "VERTEX"]
    assert suggest_landmarks([*base, "C7", "CV7"]) is None                # two C7 markers
    assert suggest_landmarks([*base, "Ann:C7", "Bob:C7"]) is None          # two subjects
    assert suggest_landmarks([*base, "c7"])["landmarks"]["c7"] == "c7"     # case does not matter


def test_a_single_tragus_is_used_and_explained() -> None:
    s = suggest_landmarks(["SACR", "C7", "LTRAG", "HEADTOP"])
    assert s["landmarks"]["head_joint"] == "LTRAG" and "out-of-plane" in s["why"]["head_joint"]
    assert s["landmarks"]["base"] == "SACR"


def test_pelvis_markers() -> None:
    assert pelvis_markers(PIG) == (["LASI", "RASI"], ["LPSI", "RPSI"])
    assert pelvis_markers(["LASI", "RASI", "SACR"]) == (["LASI", "RASI"], ["SACR"])
    assert pelvis_markers(["LASI", "LPSI", "RPSI"]) is None
