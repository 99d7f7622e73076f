// Same-machine anchor for the cycle workload: hand-vectorised C (intrinsics, f64; f32 with
// -DF32, its sums compensated as drivespace's cpu-f32 and GPU kernels, -DNOKAHAN without) at
// one instruction-set level (simd.h), the backward-facing interval of the lockstep (one motor,
// analytic curve, loss model, no grade, no wind, no discharge limit) for 512 x 512
// configurations over a drive cycle read from a CSV of time_s,speed_m_s (argv[1]; WLTC 3b:
// data/cycles/wltc3b.csv, 1800 intervals). A block of NV vectors of W lanes keeps its
// coefficients and sums in registers across the whole trace; each interval is broadcast.
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <time.h>
#include "simd.h"
#ifndef NV
#define NV 2
#endif
#define N (512*512)
#define B (W*NV)
#define MAXI 4096
enum { MASS, DRAG, RES0, ROLL1, SF, ISF, IETA, ETA, MT, PW, PW2, VCAP, CU, FE, ED, L0, LINV, REGEN, AUX, ISQ, SQ, NC };
static REAL co[NC][N], out[N];
static double iv_v[MAXI], iv_a[MAXI], iv_dt[MAXI];
static double now(){struct timespec t; clock_gettime(CLOCK_MONOTONIC,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(int argc, char **argv){
  const char *path = argc > 1 ? argv[1] : "data/cycles/wltc3b.csv";
  FILE *f = fopen(path, "r");
  if(!f){ fprintf(stderr, "cycle.c: cannot open %s\n", path); return 1; }
  double t[MAXI+1], v[MAXI+1]; int n = 0; char line[256];
  while(fgets(line, sizeof line, f) && n <= MAXI) if(sscanf(line, "%lf,%lf", &t[n], &v[n]) == 2) n++;
  fclose(f);
  int ni = n - 1;
  for(int j=0;j<ni;j++){ iv_dt[j]=t[j+1]-t[j]; iv_v[j]=0.5*(v[j]+v[j+1]); iv_a[j]=(v[j+1]-v[j])/iv_dt[j]; }
  for(int a=0;a<512;a++) for(int b=0;b<512;b++){
    int c=a*512+b; double m=150+550.0*a/511, i=4+12.0*b/511;
    double wN=400, wmax=1200, P=m*wN, m2=1450+0.5*(P-135000)/1000, J1=0.0005*P/1000;
    double k=2*i/0.616, m1=J1*k*k, mtot=m1+m2+80, g=9.81, eta=1-3.0/m;
    co[MASS][c]=mtot; co[DRAG][c]=0.5*1.225*0.3*2.1; co[RES0][c]=0.01*m2*g; co[ROLL1][c]=0.01*m2*g*3.6/161;
    co[SF][c]=k; co[ISF][c]=1/k; co[IETA][c]=1/eta; co[ETA][c]=eta; co[MT][c]=m; co[PW][c]=P; co[PW2][c]=P*wmax;
    co[VCAP][c]=wmax/k; co[CU][c]=0.02*P/(m*m); co[FE][c]=0.004*P/wN; co[ED][c]=0.002*P/(wN*wN); co[L0][c]=0.002*P;
    co[LINV][c]=0.5; co[REGEN][c]=0.6*P; co[AUX][c]=300; co[ISQ][c]=1/sqrt(0.95); co[SQ][c]=sqrt(0.95);
  }
  const V eps=SET1(1e-6), zero=ZERO(), one=SET1(1.0);
  double t0=now();
  for(int b0=0;b0<N;b0+=B){
    V C[NC][NV], e[NV], rg[NV], ms[NV], mc[NV], ec[NV], rc[NV], mcc[NV];
    for(int j=0;j<NV;j++){ for(int q=0;q<NC;q++) C[q][j]=LOAD(&co[q][b0+W*j]); e[j]=rg[j]=ms[j]=mc[j]=ec[j]=rc[j]=mcc[j]=zero; }
    for(int it=0; it<ni; it++){
      const V vv=SET1(iv_v[it]), aa=SET1(iv_a[it]), dt=SET1(iv_dt[it]), vabs=ABS(vv);
      for(int j=0;j<NV;j++){
        V force=ADD(ADD(MUL(C[MASS][j],aa),MUL(MUL(C[DRAG][j],vv),vabs)),ADD(C[RES0][j],MUL(C[ROLL1][j],vv)));
        V w=MUL(C[SF][j],vv);
        V mnet=MUL(force,C[ISF][j]);
        V md=MUL(mnet,SEL(GT(mnet,zero),C[IETA][j],C[ETA][j]));
        V inv=DIV(one,MAX(w,eps));
        V env=MIN(MIN(C[MT][j],MUL(C[PW][j],inv)),MUL(MUL(C[PW2][j],inv),inv));
        M over=GT(vv,C[VCAP][j]);
        M missed=MOR(over,GT(md,env));
        V mm=SEL(over,zero,MIN(MAX(md,SUB(zero,env)),env));
        V loss=ADD(ADD(ADD(ADD(MUL(MUL(C[CU][j],mm),mm),MUL(C[FE][j],w)),MUL(MUL(C[ED][j],w),w)),C[L0][j]),MUL(C[LINV][j],ABS(mm)));
        loss=ANDZ(GT(w,zero),loss);
        V pm=MAX(ADD(MUL(mm,w),loss),SUB(zero,C[REGEN][j]));
        V pb=ADD(pm,C[AUX][j]);
        V en=MUL(MUL(pb,dt),SEL(GE(pb,zero),C[ISQ][j],C[SQ][j]));
#if defined(F32) && !defined(NOKAHAN)
        KAHAN_ADD(e[j],ec[j],en);
        KAHAN_ADD_IF(LT(en,zero),rg[j],rc[j],SUB(zero,en));
        KAHAN_ADD_IF(missed,ms[j],mcc[j],dt);
#else
        e[j]=ADD(e[j],en);
        rg[j]=ADD(rg[j],ANDZ(LT(en,zero),SUB(zero,en)));
        ms[j]=ADD(ms[j],ANDZ(missed,dt));
#endif
        mc[j]=ADD(mc[j],ANDZ(missed,one));
      }
    }
    for(int j=0;j<NV;j++) STORE(out+b0+W*j,ADD(ADD(e[j],rg[j]),ADD(ms[j],mc[j])));
  }
  double tt=now()-t0; double cs=(double)N*ni/tt; double chk=0; for(int c=0;c<N;c+=997) chk+=out[c];
  printf("%s cycle hand %s NV=%d single-thread: %.3e config-intervals/s (%.3f s, %d intervals) [check %g]\n", PREC, ISA_NAME, NV, cs, tt, ni, chk);
  return 0;
}
