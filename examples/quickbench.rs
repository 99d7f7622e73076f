fn main() {
    let scan = drivespace::scan::Scan::load(std::path::Path::new("scans/mini-cooper-se.toml"), &[]).unwrap();
    if std::env::args().any(|a| a == "gpu") {
        let ctx = drivespace::sim::gpu::GpuContext::open(None).unwrap().expect("adapter");
        let f = drivespace::bench::bench_gpu(&ctx, &scan, 512, 2000, 3).unwrap();
        println!("{:8} {:.3e} config-steps/s  {:.3} s  {}", f.backend, f.config_steps_per_s, f.wall_s, f.detail);
        return;
    }
    for f in drivespace::bench::bench_cpu(&scan, 512, 2000, 3, 16384).unwrap() {
        println!("{:8} {:.3e} config-steps/s  {:.3} s  {}", f.backend, f.config_steps_per_s, f.wall_s, f.detail);
    }
}
