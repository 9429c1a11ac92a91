"""The paper's Table 1 (transition success %, from ../shared/DESIGN.md)."""

__all__ = ["PAPER_TABLE1"]

PAPER_TABLE1 = {
    "mountaincar": {"diayn": {"random": 0, "smooth": 0, "master": 20.8},
                    "lts": {"random": 0.2, "smooth": 50.2, "master": 100}},
    "pendulum": {"diayn": {"random": 0, "smooth": 14.2, "master": 100},
                 "lts": {"random": 1, "smooth": 100, "master": 100}},
    "cartpole": {"diayn": {"random": 1.6, "smooth": 10, "master": 36.8},
                 "lts": {"random": 0, "smooth": 25.8, "master": 48}},
    "halfcheetah": {"diayn": {"random": 0, "smooth": 29.2, "master": 44.7},
                    "lts": {"random": 0, "smooth": 43.0, "master": 78.6}},
}
