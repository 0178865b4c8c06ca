# What the evaluation scripts share (sourced by scripts/eval_v2.sh, eval_v3.sh and eval_sets.sh):
# the pybullet_data named objects (evaluation only), the 30 protocol validation objects, the 60
# validation real shapes, and the run of both that ends every evaluation.
# Sets PD, NAMED (--object PATH ...), PROTOCOL and VAL_REAL (--object pybullet_data/random_urdfs/N/N.urdf ...).
PD=$(.venv/bin/python -c "import pybullet_data; print(pybullet_data.getDataPath())")
NAMED=()
for f in objects/mug.urdf duck_vhacd.urdf teddy_vhacd.urdf jenga/jenga.urdf lego/lego.urdf cube_small.urdf \
         sphere_small.urdf block.urdf; do NAMED+=(--object "$PD/$f"); done
PROTOCOL=()
for i in $(seq 300 2 358); do PROTOCOL+=(--object "pybullet_data/random_urdfs/$i/$i.urdf"); done
VAL_REAL=()   # 60 of random_urdfs 300-399, evenly spaced (the validation real shapes)
for i in $(.venv/bin/python -c "import numpy as np; print(' '.join(str(v) for v in np.unique(np.linspace(300, 399, 60).round().astype(int))))"); do
  [ -f "$PD/random_urdfs/$i/$i.urdf" ] && VAL_REAL+=(--object "pybullet_data/random_urdfs/$i/$i.urdf")
done

# named_and_protocol OUT MODEL PLANNER_ARGS...: the named objects with PLANNER_ARGS, the lift
# protocol (3 trials) with MODEL against antipodal, then every table of OUT printed.
named_and_protocol() {
  local out=$1 model=$2
  shift 2
  .venv/bin/gpnet eval "$@" "${NAMED[@]}" --views 4 --out "$out/named" \
    --title "pybullet_data named objects" > "$out/named.log" 2>&1
  .venv/bin/gpnet protocol "${PROTOCOL[@]}" --trials 3 --planner gpnet --planner antipodal --model "$model" \
    --out "$out/protocol" > "$out/protocol.log" 2>&1
  cat "$out/val_real/table.md" "$out/test_proc/table.md" "$out/named/table.md"
  tail -20 "$out/protocol.log"
}
