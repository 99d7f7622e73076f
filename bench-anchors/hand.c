// Same-machine anchor: hand-vectorised C (intrinsics, f64; f32 with -DF32) at one
// instruction-set level (simd.h: -DISA=512, 256 or 128), a block of NV vectors of W lanes kept
// in registers for all 2000 steps; same formulas and crossing records as blk.c. In f32 the
// speed and distance sums are compensated (Kahan), as in drivespace's cpu-f32 and GPU
// kernels; -DNOKAHAN drops the compensation (the plain f32 ceiling).
#include <stdio.h>
#include <time.h>
#include "simd.h"
#ifndef NV
#define NV 4
#endif
#define N (512*512)
#define B (W*NV)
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
  const V dt=SET1(0.01), tv=SET1(100/3.6), td=SET1(402.336);
  const V eps=SET1(1e-6), zero=ZERO(), one=SET1(1.0);
  double t0=now();
  for(int b0=0;b0<N;b0+=B){
    V K[NV],MT[NV],PW[NV],PW2[NV],FF[NV],R0[NV],R1[NV],CD[NV],IM[NV],VC[NV];
    V v[NV],s[NV],ek[NV],ex0[NV],ex1[NV],dk[NV],ds0[NV],ds1[NV],dv0[NV],dv1[NV],kv[NV],ks[NV];
    for(int j=0;j<NV;j++){ int c=b0+W*j;
      K[j]=LOAD(k_+c); MT[j]=LOAD(mt+c); PW[j]=LOAD(pw+c); PW2[j]=LOAD(pw2+c);
      FF[j]=LOAD(ff+c); R0[j]=LOAD(r0+c); R1[j]=LOAD(r1+c); CD[j]=LOAD(cd+c);
      IM[j]=LOAD(im+c); VC[j]=LOAD(vc+c);
      v[j]=s[j]=ex0[j]=ex1[j]=ds0[j]=ds1[j]=dv0[j]=dv1[j]=kv[j]=ks[j]=zero; ek[j]=dk[j]=SET1(-1.0);
    }
    for(int step=0;step<2000;step++){
      V kf=SET1((REAL)step);
      for(int j=0;j<NV;j++){
        V vv=v[j], ss=s[j];
        V w=MUL(K[j],vv);
        V inv=DIV(one,MAX(w,eps));
        V me=MIN(MIN(MT[j],MUL(PW[j],inv)),MUL(MUL(PW2[j],inv),inv));
        me=ANDZ(LE(vv,VC[j]),me);
        V res=ADD(ADD(R0[j],MUL(R1[j],vv)),MUL(MUL(CD[j],vv),vv));
        V fr=ANDZ(GT(vv,zero),FF[j]);
        V a=MUL(SUB(SUB(MUL(me,K[j]),fr),res),IM[j]);
#if defined(F32) && !defined(NOKAHAN)
        V vn=vv, sn=ss; KAHAN_ADD(vn,kv[j],MUL(dt,a)); KAHAN_ADD(sn,ks[j],MUL(dt,vv));
#else
        V vn=ADD(vv,MUL(dt,a)), sn=ADD(ss,MUL(dt,vv));
#endif
        vn=MAX(MIN(vn,VC[j]),zero);
        M h=MAND(LT(ek[j],zero),GE(vn,tv));
        ek[j]=SEL(h,kf,ek[j]); ex0[j]=SEL(h,vv,ex0[j]); ex1[j]=SEL(h,vn,ex1[j]);
        M h2=MAND(LT(dk[j],zero),GE(sn,td));
        dk[j]=SEL(h2,kf,dk[j]); ds0[j]=SEL(h2,ss,ds0[j]); ds1[j]=SEL(h2,sn,ds1[j]);
        dv0[j]=SEL(h2,vv,dv0[j]); dv1[j]=SEL(h2,vn,dv1[j]);
        v[j]=vn; s[j]=sn;
      }
    }
    for(int j=0;j<NV;j++){ V o=ADD(ADD(ek[j],dk[j]),ADD(v[j],ex0[j]));
      o=ADD(o,ADD(ds0[j],dv1[j])); STORE(out+b0+W*j,o);}
  }
  double t=now()-t0; double cs=(double)N*2000/t; double chk=0; for(int c=0;c<N;c+=997) chk+=out[c];
  printf("%s hand %s NV=%d single-thread: %.3e config-steps/s (%.3f s) [check %g]\n", PREC, ISA_NAME, NV, cs, t, chk);
  return 0;
}
