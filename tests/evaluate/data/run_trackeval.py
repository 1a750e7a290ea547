"""Compute the golden TrackEval numbers for tests/evaluate (run in a throwaway venv with trackeval==1.3.0; see README)."""
import json, shutil, sys, tempfile
from pathlib import Path
import numpy as np
import trackeval

src = Path(sys.argv[1])
work = Path(tempfile.mkdtemp())
gt = work / "gt" / "MOT17-train"; shutil.copytree(src / "gt", gt)
(work / "gt" / "seqmaps").mkdir(parents=True); shutil.copy(src / "gt" / "seqmaps" / "MOT17-train.txt", work / "gt" / "seqmaps")
trk = work / "trackers" / "MOT17-train" / "synth" / "data"; trk.mkdir(parents=True)
for f in (src / "trackers").glob("*.txt"): shutil.copy(f, trk)
ev = trackeval.Evaluator({**trackeval.Evaluator.get_default_eval_config(), "PRINT_RESULTS": False, "PRINT_CONFIG": False,
                          "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False, "USE_PARALLEL": False})
ds = trackeval.datasets.MotChallenge2DBox({**trackeval.datasets.MotChallenge2DBox.get_default_dataset_config(),
      "GT_FOLDER": str(work / "gt"), "TRACKERS_FOLDER": str(work / "trackers"), "BENCHMARK": "MOT17", "SPLIT_TO_EVAL": "train",
      "PRINT_CONFIG": False, "SEQMAP_FILE": str(work / "gt" / "seqmaps" / "MOT17-train.txt")})
metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(), trackeval.metrics.Identity()]
res, _ = ev.evaluate([ds], metrics)
out = {}
for seq, r in res["MotChallenge2DBox"]["synth"].items():
    p = r["pedestrian"]; h, c, i = p["HOTA"], p["CLEAR"], p["Identity"]
    out[seq] = {"HOTA": float(np.mean(h["HOTA"])), "DetA": float(np.mean(h["DetA"])), "AssA": float(np.mean(h["AssA"])),
                "LocA": float(np.mean(h["LocA"])), "DetRe": float(np.mean(h["DetRe"])), "DetPr": float(np.mean(h["DetPr"])),
                "AssRe": float(np.mean(h["AssRe"])), "AssPr": float(np.mean(h["AssPr"])),
                "MOTA": float(c["MOTA"]), "MOTP": float(c["MOTP"]), "TP": int(c["CLR_TP"]), "FN": int(c["CLR_FN"]), "FP": int(c["CLR_FP"]),
                "IDSW": int(c["IDSW"]), "Frag": int(c["Frag"]), "MT": int(c["MT"]), "PT": int(c["PT"]), "ML": int(c["ML"]),
                "IDF1": float(i["IDF1"]), "IDP": float(i["IDP"]), "IDR": float(i["IDR"]), "IDTP": int(i["IDTP"])}
print(json.dumps(out, indent=1))
