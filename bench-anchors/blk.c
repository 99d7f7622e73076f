// Same-machine anchor: C with a block of L lanes kept in local arrays (registers/L1) for all
// 2000 steps, the block loop over configurations outside; gcc vectorises the lane loop.
#include <stdio.h>
#include <math.h>
#include <time.h>
#ifndef REAL
#define REAL double
#endif
#ifndef L
#define L 16
#endif
#define N (512*512)
static REAL k_[N], mt[N], pw[N], pw2[N], ff[N], r0[N], r1[N], cd[N], im[N], vc[N], out[N];
static double now(){struct timespec t; clock_gettime(CLOCK_MONOTONIC,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(){
  for(int a=0;a<512;a++) for(int b=0;b<512;b++){
    int c=a*512+b; double m=150+550.0*a/511, i=4+12.0*b/511;
    double wN=400, wmax=1200, P=m*wN, m2=1450+0.5*(P-135000)/1000, J1=0.0005*P/1000;
    double k=2*i/0.616, m1=J1*k*k, mtot=m1+m2+80, g=9.81;
    k_[c]=k; mt[c]=m; pw[c]=P; pw2[c]=P*wmax; ff[c]=m*0.03*k; r0[c]=0.01*m2*g; r1[c]=0.01*m2*g*3.6/161;
    cd[c]=0.5*1.225*0.3*2.1; im[c]=1/mtot; vc[c]=wmax/k;
  }
  const REAL dt=0.01, tv=100/3.6, td=402.336;
  double t0=now();
  for(int b0=0;b0<N;b0+=L){
    REAL v[L]={0}, s[L]={0}, ek[L], ex0[L]={0}, ex1[L]={0}, dk[L], ds0[L]={0}, ds1[L]={0}, dv0[L]={0}, dv1[L]={0};
    for(int l=0;l<L;l++){ek[l]=-1; dk[l]=-1;}
    for(int step=0;step<2000;step++){
      REAL kf=step;
      for(int l=0;l<L;l++){
        int c=b0+l;
        REAL vv=v[l], ss=s[l];
        REAL w=k_[c]*vv; REAL inv=1/(w>1e-6?w:1e-6);
        REAL me=mt[c]; REAL z2=pw[c]*inv; me=z2<me?z2:me; REAL z3=pw2[c]*inv*inv; me=z3<me?z3:me;
        me = vv<=vc[c]?me:0;
        REAL res=r0[c]+r1[c]*vv+cd[c]*vv*fabs(vv);
        REAL fr=vv>0?ff[c]:0;
        REAL a=(me*k_[c]-fr-res)*im[c];
        REAL vn=vv+dt*a, sn=ss+dt*vv;
        vn=vn<vc[c]?vn:vc[c]; vn=vn>0?vn:0;
        int h=(ek[l]<0)&(vn>=tv); ek[l]=h?kf:ek[l]; ex0[l]=h?vv:ex0[l]; ex1[l]=h?vn:ex1[l];
        int h2=(dk[l]<0)&(sn>=td); dk[l]=h2?kf:dk[l]; ds0[l]=h2?ss:ds0[l]; ds1[l]=h2?sn:ds1[l]; dv0[l]=h2?vv:dv0[l]; dv1[l]=h2?vn:dv1[l];
        v[l]=vn; s[l]=sn;
      }
    }
    for(int l=0;l<L;l++) out[b0+l]=ek[l]+dk[l]+v[l]+ex0[l]+ds0[l]+dv1[l];
  }
  double t=now()-t0; double cs=(double)N*2000/t;
  double chk=0; for(int c=0;c<N;c+=997) chk+=out[c];
  printf("%s L=%d single-thread: %.3e config-steps/s (%.3f s), x2 cores (ideal): %.3e [check %g]\n", sizeof(REAL)==8?"f64":"f32", L, cs, t, 2*cs, chk);
  return 0;
}
