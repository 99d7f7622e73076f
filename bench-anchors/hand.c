// Same-machine anchor: hand-vectorised C (AVX-512 intrinsics, f64), a block of NV vectors of
// 8 lanes kept in registers for all 2000 steps; same formulas and crossing records as blk.c.
#include <immintrin.h>
#include <stdio.h>
#include <time.h>
#ifndef NV
#define NV 4
#endif
#define N (512*512)
#define B (8*NV)
static double k_[N], mt[N], pw[N], pw2[N], ff[N], r0[N], r1[N], cd[N], im[N], vc[N], out[N];
static double now(){struct timespec t; clock_gettime(CLOCK_MONOTONIC,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(){
  for(int a=0;a<512;a++) for(int b=0;b<512;b++){
    int c=a*512+b; double m=150+550.0*a/511, i=4+12.0*b/511;
    double wN=400, wmax=1200, P=m*wN, m2=1450+0.5*(P-135000)/1000, J1=0.0005*P/1000;
    double k=2*i/0.616, m1=J1*k*k, mtot=m1+m2+80, g=9.81;
    k_[c]=k; mt[c]=m; pw[c]=P; pw2[c]=P*wmax; ff[c]=m*0.03*k; r0[c]=0.01*m2*g; r1[c]=0.01*m2*g*3.6/161;
    cd[c]=0.5*1.225*0.3*2.1; im[c]=1/mtot; vc[c]=wmax/k;
  }
  const __m512d dt=_mm512_set1_pd(0.01), tv=_mm512_set1_pd(100/3.6), td=_mm512_set1_pd(402.336);
  const __m512d eps=_mm512_set1_pd(1e-6), zero=_mm512_setzero_pd(), one=_mm512_set1_pd(1.0);
  double t0=now();
  for(int b0=0;b0<N;b0+=B){
    __m512d K[NV],MT[NV],PW[NV],PW2[NV],FF[NV],R0[NV],R1[NV],CD[NV],IM[NV],VC[NV];
    __m512d v[NV],s[NV],ek[NV],ex0[NV],ex1[NV],dk[NV],ds0[NV],ds1[NV],dv0[NV],dv1[NV];
    for(int j=0;j<NV;j++){ int c=b0+8*j;
      K[j]=_mm512_loadu_pd(k_+c); MT[j]=_mm512_loadu_pd(mt+c); PW[j]=_mm512_loadu_pd(pw+c); PW2[j]=_mm512_loadu_pd(pw2+c);
      FF[j]=_mm512_loadu_pd(ff+c); R0[j]=_mm512_loadu_pd(r0+c); R1[j]=_mm512_loadu_pd(r1+c); CD[j]=_mm512_loadu_pd(cd+c);
      IM[j]=_mm512_loadu_pd(im+c); VC[j]=_mm512_loadu_pd(vc+c);
      v[j]=s[j]=ex0[j]=ex1[j]=ds0[j]=ds1[j]=dv0[j]=dv1[j]=zero; ek[j]=dk[j]=_mm512_set1_pd(-1.0);
    }
    for(int step=0;step<2000;step++){
      __m512d kf=_mm512_set1_pd((double)step);
      for(int j=0;j<NV;j++){
        __m512d vv=v[j], ss=s[j];
        __m512d w=_mm512_mul_pd(K[j],vv);
        __m512d inv=_mm512_div_pd(one,_mm512_max_pd(w,eps));
        __m512d me=_mm512_min_pd(_mm512_min_pd(MT[j],_mm512_mul_pd(PW[j],inv)),_mm512_mul_pd(_mm512_mul_pd(PW2[j],inv),inv));
        me=_mm512_maskz_mov_pd(_mm512_cmp_pd_mask(vv,VC[j],_CMP_LE_OQ),me);
        __m512d res=_mm512_add_pd(_mm512_add_pd(R0[j],_mm512_mul_pd(R1[j],vv)),_mm512_mul_pd(_mm512_mul_pd(CD[j],vv),vv));
        __m512d fr=_mm512_maskz_mov_pd(_mm512_cmp_pd_mask(vv,zero,_CMP_GT_OQ),FF[j]);
        __m512d a=_mm512_mul_pd(_mm512_sub_pd(_mm512_sub_pd(_mm512_mul_pd(me,K[j]),fr),res),IM[j]);
        __m512d vn=_mm512_add_pd(vv,_mm512_mul_pd(dt,a)), sn=_mm512_add_pd(ss,_mm512_mul_pd(dt,vv));
        vn=_mm512_max_pd(_mm512_min_pd(vn,VC[j]),zero);
        __mmask8 h=_mm512_cmp_pd_mask(ek[j],zero,_CMP_LT_OQ)&_mm512_cmp_pd_mask(vn,tv,_CMP_GE_OQ);
        ek[j]=_mm512_mask_mov_pd(ek[j],h,kf); ex0[j]=_mm512_mask_mov_pd(ex0[j],h,vv); ex1[j]=_mm512_mask_mov_pd(ex1[j],h,vn);
        __mmask8 h2=_mm512_cmp_pd_mask(dk[j],zero,_CMP_LT_OQ)&_mm512_cmp_pd_mask(sn,td,_CMP_GE_OQ);
        dk[j]=_mm512_mask_mov_pd(dk[j],h2,kf); ds0[j]=_mm512_mask_mov_pd(ds0[j],h2,ss); ds1[j]=_mm512_mask_mov_pd(ds1[j],h2,sn);
        dv0[j]=_mm512_mask_mov_pd(dv0[j],h2,vv); dv1[j]=_mm512_mask_mov_pd(dv1[j],h2,vn);
        v[j]=vn; s[j]=sn;
      }
    }
    for(int j=0;j<NV;j++){ __m512d o=_mm512_add_pd(_mm512_add_pd(ek[j],dk[j]),_mm512_add_pd(v[j],ex0[j]));
      o=_mm512_add_pd(o,_mm512_add_pd(ds0[j],dv1[j])); _mm512_storeu_pd(out+b0+8*j,o);}
  }
  double t=now()-t0; double cs=(double)N*2000/t; double chk=0; for(int c=0;c<N;c+=997) chk+=out[c];
  printf("f64 hand AVX-512 NV=%d single-thread: %.3e config-steps/s (%.3f s) [check %g]\n", NV, cs, t, chk);
  return 0;
}
