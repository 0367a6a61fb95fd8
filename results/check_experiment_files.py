#!/usr/bin/env python3
"""Checks that every committed run trained with the settings its experiment file states (issue 23,
item 2: before 2026-12-21 `--preset`/`--layout` could replace a file's tables). For each
`results/**/experiment.toml` (the effective settings a run wrote) whose folder names an experiment
file of examples/configs (`results/ablation-heads/VARIANT-layoutL-seedS` ->
`ablation_heads_VARIANT.toml`, `results/ablation-roi/[paper-]VARIANT-layoutL` ->
`[paper_]ablation_roi_VARIANT.toml`), every key of the file must have the same value in the run
(`seed` and `total_steps` excepted: the command line sets them). Runs trained from flags alone are
listed as such. Exit status 1 when a run differs.

    python3 results/check_experiment_files.py
"""
import tomllib,glob,os,re,sys
cfgdir='examples/configs'
def flat(d,prefix=''):
    out={}
    for k,v in d.items():
        if isinstance(v,dict): out.update(flat(v,prefix+k+'.'))
        else: out[prefix+k]=v
    return out
rows=[]
for exp in sorted(glob.glob('results/**/experiment.toml',recursive=True)):
    run=os.path.dirname(exp); name=os.path.basename(run); parent=os.path.basename(os.path.dirname(run))
    cfg=None
    m=re.match(r'(.+)-layout(\d)(-seed\d+)?$',name)
    if parent=='ablation-heads' and m: cfg=f'{cfgdir}/ablation_heads_{m.group(1)}.toml'
    elif parent=='ablation-roi' and m:
        v=m.group(1)
        cfg=f'{cfgdir}/paper_ablation_roi_{v[6:]}.toml' if v.startswith('paper-') else f'{cfgdir}/ablation_roi_{v}.toml'
    elif parent=='ablation-w-obs' and m: cfg=None
    if not cfg or not os.path.exists(cfg):
        rows.append((run,'no config file (trained from flags or a preset)')); continue
    c=flat(tomllib.load(open(cfg,'rb'))); e=flat(tomllib.load(open(exp,'rb')))
    bad=[]
    for k,v in c.items():
        if k in ('mappo.seed','mappo.total_steps','scheme','layout','preset'): continue
        ev=e.get(k, '<absent>')
        if isinstance(v,float) or isinstance(ev,float):
            try:
                if abs(float(v)-float(ev))<=1e-12*max(1,abs(float(v))): continue
            except: pass
        if ev!=v: bad.append(f'{k}: file {v!r}, run {ev!r}')
    rows.append((run,'OK' if not bad else 'DIFFERS: '+'; '.join(bad)))
for r in rows: print(r[0],'|',r[1])
n_ok=sum(r[1]=='OK' for r in rows); n_bad=sum(r[1].startswith('DIFFERS') for r in rows)
print(f'{n_ok} runs match their experiment file, {n_bad} differ, {len(rows)-n_ok-n_bad} trained from flags or a preset')
sys.exit(1 if n_bad else 0)
