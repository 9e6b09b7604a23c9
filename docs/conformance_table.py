"""The README's conformance table: runs `sinew sample --vertices` for every model under
../shared/assets at every (animation, time) its ../shared/oracle file lists, and prints the
worst error of node world matrices, vertex positions and normals against the oracle, with
the tolerances of ../shared/oracle/README.md ("Tolerances").

    cargo build --release -p sinew-cli
    python3 docs/conformance_table.py target/release/sinew

The conformance tests (tests/animation_oracle.rs, skinning_oracle.rs, pipeline_oracle.rs)
check the same tolerances; this script only prints the figures."""
import json, subprocess, sys, os, collections, tempfile
HERE=os.path.dirname(os.path.abspath(__file__))
ASSETS=os.environ.get('SINEW_ASSETS', os.path.join(HERE,'..','..','shared','assets'))
ORACLE=os.environ.get('SINEW_ORACLE', os.path.join(HERE,'..','..','shared','oracle'))
SINEW=sys.argv[1]
OUT=os.path.join(tempfile.gettempdir(),'sinew-conformance-sample.json')
models=[]
for d,_,fs in os.walk(ASSETS):
    for f in fs:
        if f.endswith(('.gltf','.glb')): models.append(os.path.relpath(os.path.join(d,f),ASSETS))
models.sort()
for rel in models:
    o=json.load(open(f'{ORACLE}/{rel}.json'))
    lo=[float('inf')]*3; hi=[-float('inf')]*3
    def add(p):
        for k in range(3): lo[k]=min(lo[k],p[k]); hi[k]=max(hi[k],p[k])
    for s in o['samples']:
        for key in ('nodes','extraNodes'):
            for n in s.get(key) or []: add(n['world'][12:15])
        for p in s['primitives']:
            pos=p['positions']
            for i in range(0,len(pos),3): add(pos[i:i+3])
    d=sum((h-l)**2 for l,h in zip(lo,hi))**0.5
    groups=collections.OrderedDict()
    for s in o['samples']: groups.setdefault(s['anim'],[]).append(s['time'])
    wm=wp=wn=0.0; nverts=0; nsamples=0
    for anim,times in groups.items():
        out=OUT
        a='rest' if anim is None else str(anim)
        subprocess.run([SINEW,'sample',f'{ASSETS}/{rel}','--anim',a,'--times',','.join(repr(t) for t in times),'--vertices','-o',out],check=True,capture_output=True)
        got=json.load(open(out))
        gs={(s['anim'],s['time']):s for s in got['samples']}
        for s in o['samples']:
            if s['anim']!=anim: continue
            g=gs.get((anim,s['time']))
            if g is None:
                # times are printed back as f32; match by closeness
                g=min((x for x in got['samples'] if x['anim']==anim), key=lambda x: abs(x['time']-s['time']))
            nsamples+=1
            gn={n['index']:n for key in ('nodes','extraNodes') for n in (g.get(key) or [])}
            for key in ('nodes','extraNodes'):
                for n in s.get(key) or []:
                    w=gn[n['index']]['world']
                    wm=max(wm,max(abs(x-y) for x,y in zip(n['world'],w)))
            gp={(p['mesh'],p['primitive'],p['node']):p for p in g['primitives']}
            for p in s['primitives']:
                q=gp[(p['mesh'],p['primitive'],p['node'])]
                k=p.get('vertexStride',1)
                qpos=q['positions']
                for i in range(0,len(p['positions'])//3):
                    j=i*k
                    nverts+=1
                    wp=max(wp,max(abs(p['positions'][3*i+c]-qpos[3*j+c]) for c in range(3)))
                    if p.get('normals') and q.get('normals'):
                        wn=max(wn,max(abs(p['normals'][3*i+c]-q['normals'][3*j+c]) for c in range(3)))
    tm=1e-4*max(1,d); tp=1e-4*max(0.1,d)
    ok = wm<=tm and wp<=tp and wn<=1e-3
    print(f"{rel}\t{nsamples}\t{nverts}\t{wm:.2e}\t{tm:.1e}\t{wp:.2e}\t{tp:.1e}\t{wn:.2e}\t{'match' if ok else 'MISMATCH'}", flush=True)
