"""The seed paper's reported results (SPEC §8.1, §8.2), for the tables and figures that set runs beside them."""

PAPER = {  # Tables I and II; None = "fail"
    "table1": {"baseline": {"0.5": 0.72, "0.2": 0.65, "0.1": 0.40, "0.07": 0.0},
               "clamp": {"0.5": 0.73, "0.2": 0.73, "0.1": 0.63, "0.07": 0.24}},
    "table2": {"baseline": {"gap": None, "gap_test": None}, "clamp": {"gap": 0.81, "gap_test": 0.76}},
}
PAPER_BUDGET = {"table1": "60M frames, 32 workers", "table2": "30M frames, 16 workers"}
# Fig. 6 (left), as the text states it (SPEC §8.3; the figure's data are not published): the ADR tolerance each reward
# reached and when, in the paper's Corridor-env training of 60M frames. (frames, tolerance_m, what the text says)
PAPER_FIG6 = {"clamp": (40e6, 0.05, "0.05 m about 20M frames before the end of 60M"),
              "baseline": (60e6, 0.1, "only 0.1 m at 60M")}
