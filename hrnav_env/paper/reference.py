"""The numbers printed in the paper (Palm & Lilienthal, Sensors 24 (2024) 3303), as data.

Transcribed from Tables 1-3 of Section 6 so that the report can set them beside ours.
Where the printed tables contradict themselves, the values are kept as printed and the
report says so (see :mod:`hrnav_env.paper.report`, "Deviations and interpretations").
"""

from __future__ import annotations

# ----------------------------------------------------------------------------- Table 1
#: Table 1 columns: (input std rad, membership, sector deg). The printed header is
#: garbled: "0.02 | Gauss, Bell Shaped (GB) | | | Gauss | 0.05 GB" over six columns. We read
#: columns 1-4 as generalised-bell ("GB") sets at 60, 30, 15 and 7.5 deg, column 5 as
#: Gaussian sets at 7.5 deg and column 6 as bell sets at 7.5 deg with 0.05 rad (its
#: non-fuzzy std 0.366 is 2.5 x the 0.02 rad value). The text supports this reading: it
#: says 0.02 rad "show a better match for Gaussian" sets, "see columns 4 and 5", and the
#: paper's own fuzzy measured / computed std_xc is 0.225 / 0.126 in column 4 but 0.164 /
#: 0.144 in column 5, so column 5 is the Gaussian one.
TABLE1_COLUMNS = (
    (0.02, "bell", 60.0),
    (0.02, "bell", 30.0),
    (0.02, "bell", 15.0),
    (0.02, "bell", 7.5),
    (0.02, "gaussian", 7.5),
    (0.05, "bell", 7.5),
)

#: The other reading of the header (columns 1-4 Gaussian, column 5 bell), which the text
#: contradicts; the report sets its agreement beside that of :data:`TABLE1_COLUMNS`.
TABLE1_COLUMNS_GAUSSIAN_FIRST = (
    (0.02, "gaussian", 60.0),
    (0.02, "gaussian", 30.0),
    (0.02, "gaussian", 15.0),
    (0.02, "gaussian", 7.5),
    (0.02, "bell", 7.5),
    (0.05, "bell", 7.5),
)

#: Sector sizes (deg) whose fuzzy "measured" values the membership width is fitted to: the
#: coarse sectors are dominated by the fuzzy model's offset from the exact crossing.
FINE_SECTORS = (15.0, 7.5)

#: Table 1 rows, one value per column of :data:`TABLE1_COLUMNS`. ``computed`` is the
#: (fuzzy) statistical linearization, ``measured`` a Monte-Carlo simulation of the
#: (fuzzy) crossing; ``nonfuzzy`` / ``fuzzy`` as in the paper's row labels.
TABLE1 = {
    ("nonfuzzy", "computed", "std_xc"): (0.143, 0.140, 0.138, 0.125, 0.144, 0.366),
    ("fuzzy", "computed", "std_xc"): (0.220, 0.184, 0.140, 0.126, 0.144, 0.367),
    ("nonfuzzy", "measured", "std_xc"): (0.160, 0.144, 0.138, 0.126, 0.142, 0.368),
    ("fuzzy", "measured", "std_xc"): (0.555, 0.224, 0.061, 0.225, 0.164, 0.381),
    ("nonfuzzy", "computed", "std_yc"): (0.128, 0.132, 0.123, 0.114, 0.124, 0.303),
    ("fuzzy", "computed", "std_yc"): (0.092, 0.087, 0.120, 0.112, 0.122, 0.299),
    ("nonfuzzy", "measured", "std_yc"): (0.134, 0.120, 0.123, 0.113, 0.129, 0.310),
    ("fuzzy", "measured", "std_yc"): (0.599, 0.171, 0.034, 0.154, 0.139, 0.325),
    ("nonfuzzy", "computed", "rho"): (0.576, 0.541, 0.588, 0.561, 0.623, 0.669),
    ("fuzzy", "computed", "rho"): (-0.263, 0.272, 0.478, 0.506, 0.592, 0.592),
    ("nonfuzzy", "measured", "rho"): (0.572, 0.459, 0.586, 0.549, 0.660, 0.667),
    ("fuzzy", "measured", "rho"): (0.380, 0.575, 0.990, 0.711, 0.635, 0.592),
}

# ----------------------------------------------------------------------------- Table 2
#: Table 2: computed covariance ``P``, measured covariance, std_xc and std_yc as
#: (computed, measured). ``None`` where the paper prints nothing. The "direct solution"
#: std_yc measured is printed "128", read as 0.128.
TABLE2 = {
    "2 inputs, sigma points": dict(
        P=((0.0213, 0.0114), (0.0114, 0.0159)),
        covar=((0.0264, 0.0146), (0.0146, 0.0166)),
        std_xc=(0.145, 0.144), std_yc=(0.126, 0.134)),
    "2 inputs, stat. lin.": dict(
        P=None, covar=None, std_xc=(0.144, 0.142), std_yc=(0.124, 0.129)),
    "6 inputs": dict(
        P=((0.0235, 0.0127), (0.0127, 0.0165)),
        covar=((0.0213, 0.0131), (0.0131, 0.0182)),
        std_xc=(0.135, 0.145), std_yc=(0.122, 0.134)),
    "direct solution": dict(
        P=((0.0234, 0.0133), (0.0133, 0.0151)),
        covar=((0.0264, 0.0146), (0.0146, 0.0166)),
        std_xc=(0.152, 0.162), std_yc=(0.128, 0.128)),
    "inverse solution": dict(
        P=((0.4666e-3, 0.0522e-3), (0.0522e-3, 0.4744e-3)),
        covar=((0.4841e-3, -0.0190e-3), (-0.0190e-3, 0.396e-3)),
        std_xc=(0.0215, 0.0220), std_yc=(0.0217, 0.0190)),
}

#: The 6-input text below the 8x8 matrix of Section 6.2 gives sigma_xc = 0.153,
#: sigma_yc = 0.122, while Table 2's row prints 0.135 / 0.122 with the same P.
SIX_INPUT_TEXT_STD = (0.153, 0.122)

# ----------------------------------------------------------------------------- Table 3
#: Table 3, moving robot and human at t_1 .. t_5 (0.58 .. 4.58 s).
TABLE3 = (
    dict(P=((0.0220, 0.0017), (0.0017, 0.0163)), covar=((0.0246, -0.0002), (-0.0002, 0.0202)),
         std_xc=(0.148, 0.156), std_yc=(0.127, 0.142)),
    dict(P=((0.0198, 0.0023), (0.0023, 0.0138)), covar=((0.0222, 0.0018), (0.0018, 0.0153)),
         std_xc=(0.140, 0.148), std_yc=(0.117, 0.123)),
    dict(P=((0.0168, 0.0030), (0.0030, 0.0107)), covar=((0.0140, 0.0040), (0.0040, 0.0088)),
         std_xc=(0.129, 0.118), std_yc=(0.103, 0.093)),
    dict(P=((0.0151, 0.0029), (0.0029, 0.0083)), covar=((0.0127, 0.0014), (0.0014, 0.0073)),
         std_xc=(0.122, 0.112), std_yc=(0.091, 0.085)),
    dict(P=((0.0125, 0.0023), (0.0023, 0.0061)), covar=((0.0102, 0.0030), (0.0030, 0.0056)),
         std_xc=(0.112, 0.101), std_yc=(0.078, 0.074)),
)

#: Sigma-point parameters the paper calls "a usual choice" (Section 5.1).
PAPER_ALPHA, PAPER_KAPPA = 1e-2, 0.0
