#!/usr/bin/env bash
# The GPU measurements of issues 16 (and 14) in one script, for the device machine (run from the repository root there).
#
# Here, before the calls (the airway data must travel as an ignored, carried folder; it is never committed):
#   ../shared/tools/gpu-warp 1.20.1     # packs Warp into three parts under .gpu/
#   mkdir -p .gpujob && echo /.gpujob/ >> .git/info/exclude && cp -r ../shared/data/artisynth-airway .gpujob/data
#   mkdir -p .gpu/a .gpu/b && cat .gpu/part0/* .gpu/part1/* .gpu/part2/* > /tmp/w.tar.xz &&
#     split -n 2 -d -a 1 /tmp/w.tar.xz /tmp/w.tar.xz. && mv /tmp/w.tar.xz.0 .gpu/a/ && mv /tmp/w.tar.xz.1 .gpu/b/
# Two calls carry Warp (each call may carry 64 MiB; the halves are 49 MiB). Stage it under /tmp on the
# machine: ignored folders that a call does not carry (.gpu/...) are gone by the next call, /tmp stays
# while the machine is warm (30 s after a call):
#   run(carry=[".gpu/a", ".gpujob"], command="mkdir -p /tmp/wp && cp .gpu/a/* /tmp/wp/")
#   run(carry=[".gpu/b", ".gpujob"], command="cp .gpu/b/* /tmp/wp/ && mkdir -p /tmp/site && cat /tmp/wp/w.tar.xz.* |
#       python3 -c \"import sys,tarfile; tarfile.open(fileobj=sys.stdin.buffer, mode='r|xz').extractall('/tmp/site')\" &&
#       bash docs/experiments/gpu_job.sh swallow skinning")
# Every later call while the machine is warm: run(carry=[".gpujob"], command="bash docs/experiments/gpu_job.sh MODE ...")
# (seen 2026-12-25 on an H100: the machine came at the first request, the two calls took 0.2 s each).
# PARDISO there (the host has no MKL): carry MKL's runtime too (~60 MB xz; the libraries MKL loads here for
# a sequential LP64 PARDISO: rt, core, intel_lp64, sequential, def, vml_def, avx2, vml_avx2, and pypardiso):
#   tar -cf - -C .venv/lib libmkl_{rt,core,intel_lp64,sequential,def,vml_def,avx2,vml_avx2}.so.3 \
#     -C python3.11/site-packages pypardiso | xz -6 -T2 > /tmp/mkl.tar.xz
# split everything (Warp + MKL) into parts of <= 55 MB, stage them all under /tmp/wp, and unpack MKL into /tmp/mkl;
# this script then exports what PARDISO needs (PYPARDISO_MKL_RT, LD_LIBRARY_PATH, MKL_THREADING_LAYER=SEQUENTIAL).
# At most 8 files come back from $OUT per call: keep to about two modes a call.
# Each MODE writes JSON (and its stderr) under $OUT:
#   swallow | swallow_dfsph   docs/experiments/swallow_profile.py: the 1 s swallow at the paper's resolution,
#                             per phase (tongue + contact, walls, liquid, record); SWALLOW_LIMIT (s), SWALLOW_T (s)
#   skinning                  skinning at 1e6, 4.2e6 and 1.68e7 vertices, linear and dual-quaternion (SKIN_LIMIT s);
#                             each row also goes to skinning.err as it is measured
#   bench                     SPH neighbours, sub-step, both bolus solvers; the SPH device check (cell grids vs
#                             cKDTree, tiled lists vs brute force, both solvers vs CPU)
#   benchfull                 FEM elements, PCG steps and the tongue step, acoustics
#   sphprofile                the per-kernel SPH profile of both solvers
#   minres                    docs/experiments/minres_tongue.py: the tongue's saddle-point step (hard
#                             incompressibility), Warp MINRES on cuda:0 next to the host direct KKT solve,
#                             iterations and ms per step, MINRES_STEPS steps (default 20) -> $OUT/minres.json
set -u
site=/tmp/site; [ -d "$site/warp" ] || site=$PWD/.gpu/site
export PYTHONPATH=$site PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache WARPSKIN_AIRWAY_DATA=$PWD/.gpujob/data
if [ -f /tmp/mkl/libmkl_rt.so.3 ]; then  # PARDISO: MKL's runtime carried over (see the header), sequential
  export PYTHONPATH=$PYTHONPATH:/tmp/mkl LD_LIBRARY_PATH=/tmp/mkl${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH} PYPARDISO_MKL_RT=/tmp/mkl/libmkl_rt.so.3 \
    MKL_THREADING_LAYER=SEQUENTIAL MKL_INTERFACE_LAYER=LP64 MKL_ENABLE_INSTRUCTIONS=AVX2
  python3 -c "from warpskin.dynamics.pardiso import _lib; import warpskin.dynamics.pardiso as p; print('pardiso', _lib() is not None, p.LOAD_ERROR)" > $OUT/pardiso.txt 2>&1
fi
python3 -m pip install -q --no-deps --no-build-isolation -e . > $OUT/pip.log 2>&1 || { cat $OUT/pip.log; exit 1; }
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.mem --format=csv > $OUT/gpu.txt 2>&1
D=.gpujob/data
for mode in "$@"; do
case "$mode" in
skinning)   # the SoA skinning tables (rows also on stderr as they come)
  timeout ${SKIN_LIMIT:-240} warpskin bench skinning --device cuda:0 --json --vertices 1000000 4194304 16777216 --numpy-max 1.1e6 --cases linear dual-quaternion > $OUT/skinning.json 2> $OUT/skinning.err
  ;;
bench)
  timeout 100 warpskin bench sph --device cuda:0 --json --sizes 10000,100000 --cases neighbours,step,bolus,bolus_dfsph --bolus-time 0.05 > $OUT/sph.json 2> $OUT/sph.err
  timeout 150 python3 docs/experiments/sph_cuda_check.py cuda:0 > $OUT/sph_cuda_check.json 2> $OUT/sph_cuda_check.err
  ;;
benchfull)
  timeout 150 warpskin bench fem --device cuda:0 --json > $OUT/fem.json 2> $OUT/fem.err
  timeout 45 warpskin bench acoustics --device cuda:0 --json --airway $D > $OUT/acoustics.json 2> $OUT/acoustics.err
  ;;
sphprofile)
  ( timeout 50 python3 docs/experiments/sph_profile.py cuda:0 0.01 wcsph; timeout 50 python3 docs/experiments/sph_profile.py cuda:0 0.01 dfsph ) > $OUT/sph_profile.txt 2>&1
  ;;
minres)
  timeout ${MINRES_LIMIT:-300} python3 docs/experiments/minres_tongue.py cuda:0 $D ${MINRES_STEPS:-20} > $OUT/minres.json 2> $OUT/minres.err
  echo "minres rc=$?"; tail -c 1500 $OUT/minres.err; head -c 800 $OUT/minres.json
  ;;
swallow|swallow_dfsph)
  solver=wcsph; [ "$mode" = swallow_dfsph ] && solver=dfsph
  timeout ${SWALLOW_LIMIT:-400} python3 docs/experiments/swallow_profile.py cuda:0 $D ${SWALLOW_T:-1.0} solver=$solver > $OUT/$mode.json 2> $OUT/$mode.err
  echo "$mode rc=$?"; tail -c 1500 $OUT/$mode.err; tail -c 2500 $OUT/$mode.json
  ;;
esac
done
tail -c 600 $OUT/*.err 2>/dev/null; head -c 3000 $OUT/sph_profile.txt 2>/dev/null
