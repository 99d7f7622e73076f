// Same-machine anchor for the reference workload: auto-vectorised C, configurations stepped through memory
// (outer loop over steps, inner loop over all configurations), Mini couplings, Euler 0.01 s,
// 512x512 grid, 2000 steps, t100 and quarter-mile crossing records, no early exit.
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <time.h>
#ifndef REAL
#define REAL double
#endif
#define N (512*512)
static REAL k_[N], mt[N], pw[N], pw2[N], ff[N], r0[N], r1[N], cd[N], im[N], vc[N];
static REAL v[N], s[N], ek[N], ex0[N], ex1[N], dk[N], ds0[N], ds1[N], dv0[N], dv1[N];
static double now(){struct timespec t; clock_gettime(CLOCK_MONOTONIC,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(){
  for(int a=0;a<512;a++) for(int b=0;b<512;b++){
    int c=a*512+b; double m=150+550.0*a/511, i=4+12.0*b/511;
    double wN=400, wmax=1200, P=m*wN, m2=1450+0.5*(P-135000)/1000, J1=0.0005*P/1000;
    double k=2*i/0.616, m1=J1*k*k, mtot=m1+m2+80, g=9.81;
    k_[c]=k; mt[c]=m; pw[c]=P; pw2[c]=P*wmax; ff[c]=m*0.03*k; r0[c]=0.01*m2*g; r1[c]=0.01*m2*g*3.6/161;
    cd[c]=0.5*1.225*0.3*2.1; im[c]=1/mtot; vc[c]=wmax/k; v[c]=0; s[c]=0; ek[c]=-1; dk[c]=-1;
  }
  const REAL dt=0.01, tv=100/3.6, td=402.336;
  double t0=now();
  for(int step=0;step<2000;step++){
    REAL kf=step;
    #pragma GCC ivdep
    for(int c=0;c<N;c++){
      REAL vv=v[c], ss=s[c];
      REAL w=k_[c]*vv; REAL inv=1/(w>1e-6?w:1e-6);
      REAL me=mt[c]; REAL z2=pw[c]*inv; me=z2<me?z2:me; REAL z3=pw2[c]*inv*inv; me=z3<me?z3:me;
      me = vv<=vc[c]?me:0;
      REAL res=r0[c]+r1[c]*vv+cd[c]*vv*fabs(vv);
      REAL fr=vv>0?ff[c]:0;
      REAL a=(me*k_[c]-fr-res)*im[c];
      REAL vn=vv+dt*a, sn=ss+dt*vv;
      vn=vn<vc[c]?vn:vc[c]; vn=vn>0?vn:0;
      int h=(ek[c]<0)&(vn>=tv); ek[c]=h?kf:ek[c]; ex0[c]=h?vv:ex0[c]; ex1[c]=h?vn:ex1[c];
      int h2=(dk[c]<0)&(sn>=td); dk[c]=h2?kf:dk[c]; ds0[c]=h2?ss:ds0[c]; ds1[c]=h2?sn:ds1[c]; dv0[c]=h2?vv:dv0[c]; dv1[c]=h2?vn:dv1[c];
      v[c]=vn; s[c]=sn;
    }
  }
  double t=now()-t0; double cs=(double)N*2000/t;
  double chk=0; for(int c=0;c<N;c+=997) chk+=ek[c]+v[c];
  printf("%s single-thread: %.3e config-steps/s (%.3f s), x2 cores (ideal): %.3e  [check %g]\n", sizeof(REAL)==8?"f64":"f32", cs, t, 2*cs, chk);
  return 0;
}
