//! `tssr`: the command-line tool. Thin glue over the library crates; every command is one file in
//! `commands/`. Exit codes: 0 success, 1 runtime error, 2 usage error.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tssr_kernels::matmul::Precision;

mod args;
mod commands;

/// The system allocator re-faults big tensor buffers on every step; mimalloc keeps them.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod report;

#[derive(Parser)]
#[command(name = "tssr", version, about = "TSSR: artist-style triangle meshes from point clouds (discrete diffusion)")]
struct Cli {
    /// CPU threads for the model's kernels (default: every core), e.g. to run two jobs side by side.
    #[arg(long, global = true, value_parser = clap::value_parser!(u64).range(1..=1024))]
    threads: Option<u64>,
    /// Precision of the network's matrix products: f32, or bf16 operands with f32 sums (CPUs with
    /// AVX512-BF16: AMD Zen 4 and later, Intel Cooper Lake / Sapphire Rapids and later; weights,
    /// gradients and optimiser state stay f32; CPU only: on CUDA the products stay f32).
    /// docs/performance.md has what it gains and costs.
    #[arg(long, global = true, value_name = "PRECISION", default_value_t = Precision::F32)]
    matmul: Precision,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Topology report of a mesh (faces, vertices, components, boundary/non-manifold edges, ...).
    Inspect(commands::inspect::Args),
    /// Mesh → tokens (one face per line, 9 integers), method.md §1.
    Tokenize(commands::tokenize::Args),
    /// Tokens → mesh in the normalised frame (z up).
    Detokenize(commands::detokenize::Args),
    /// Area-uniform surface samples with face normals.
    Sample(commands::sample::Args),
    /// HD, CD-L1, CD-L2, NC and F1 of a predicted mesh against a ground truth, method.md §6.
    Metrics(commands::metrics::Args),
    /// Write seeded procedural low-poly shapes (OBJ files and a manifest).
    Shapes(commands::shapes::Args),
    /// Render a mesh (optionally beside its input points) to PNG.
    Render(commands::render::Args),
    /// Describe a model config (resolved, with parameter counts) or a checkpoint.
    Info(commands::info::Args),
    /// Train a model (method.md §4): procedural shapes and/or mesh folders; checkpoints; --resume.
    Train(Box<commands::train::Args>),
    /// Generate an N-face mesh for a mesh or point cloud (method.md §5, Algorithm 2).
    Generate(Box<commands::generate::Args>),
    /// Regenerate a region of a mesh (a box or a face list), the rest kept face for face.
    Inpaint(Box<commands::inpaint::Args>),
    /// Evaluate a model on held-out shapes or meshes (method.md §6): CSV, JSON, Markdown, HTML.
    Eval(Box<commands::eval::Args>),
    /// Held-out masked-token accuracy of a checkpoint, also with the point clouds swapped between
    /// shapes (is the point cloud used?).
    Validate(commands::validate::Args),
    /// A training checkpoint → a weights-only inference checkpoint.
    Export(commands::export::Args),
    /// The element-wise mean of several checkpoints' weights (checkpoint averaging) → an inference checkpoint.
    Average(commands::average::Args),
    /// The authors' released checkpoint folder → a tssr checkpoint (model commands also take the folder).
    Import(commands::import::Args),
    /// Tools for the released checkpoint: `replay` a fixture of the official code's outputs.
    #[command(subcommand)]
    Official(commands::official::Official),
    /// The main job on built-in data: shapes and example meshes through the whole pipeline.
    Demo(commands::demo::Args),
    /// Benchmarks (numbers for the notes; not tests).
    #[command(subcommand)]
    Bench(commands::bench::Bench),
}

/// mimalloc's `mi_option_purge_delay` (index 15 of `mi_option_e` in mimalloc.h, v2 and v3).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Stack of each rayon worker, the command's thread among them: the main thread's 8 MiB (candle
/// walks the autograd graph recursively); untouched pages cost nothing.
const WORKER_STACK: usize = 8 << 20;

/// Runs the command on a worker of rayon's global pool instead of the main thread. candle's
/// element-wise ops and the glue between kernels run on the command's thread; on a worker, each
/// parallel call it makes (matmuls, fused kernels, attention) is split on the spot, the thread taking
/// a share of the work, where from outside the pool the job is queued for the workers and the main
/// thread sleeps until they are done (a wake-up and a sleep per call, thousands per step). Measured
/// on the 2-core AMD EPYC, alternating in one sitting (`bench model --config configs/tiny-full.toml
/// --batch 2`): train step at 100 faces 677 / 730 / 616 → 629 / 624 / 570 ms, at 500 faces 7,221 →
/// 6,929 ms. `--threads` (RAYON_NUM_THREADS) sets the pool's size as before.
fn on_rayon_worker<R: Send>(run: impl FnOnce() -> R + Send) -> R {
    // Fails only if the pool was already built, which nothing before this point does.
    let _ = rayon::ThreadPoolBuilder::new().stack_size(WORKER_STACK).build_global();
    rayon::scope(|_| run())
}

fn main() -> ExitCode {
    // A closed pipe (`tssr info … | head`) ends the process quietly, as for any Unix tool, instead of
    // a panic in `println!`.
    #[cfg(unix)]
    // SAFETY: restores the default disposition of one signal before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Never hand freed pages back to the OS: candle frees and re-allocates the same large buffers
    // every step, and each purge makes the next step fault and zero them again (12 % of a training
    // step at 100 faces; `MIMALLOC_PURGE_DELAY` in the environment still overrides this).
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets a plain integer option; mimalloc reads options atomically.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
    let cli = Cli::parse(); // usage errors exit with 2

    // Read by rayon's global pool (not built yet: nothing has run in parallel) and by candle's
    // matmul, which without it uses the physical core count (counted once: vendor/README.md, 3).
    if let Some(n) = cli.threads {
        std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    }
    // candle runs its element-wise ops on a pool of its own whose idle workers spin (25,000 rounds)
    // before they sleep, on the cores where rayon's workers run the matmuls, our fused kernels and
    // attention. Measured on 2 cores (tiny-full, 100 faces): a train step 1,050 → 870 ms with this
    // pool off (element-wise ops on the calling thread), 1,000 ms with the spinning off instead; the
    // forward pass and generation gain too. `CANDLE_NUM_THREADS` in the environment still overrides.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
    if let Err(e) = tssr_kernels::matmul::set_precision(cli.matmul) {
        eprintln!("error: --matmul {}: {e}", cli.matmul);
        return ExitCode::from(1);
    }
    let run = move || match cli.command {
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Tokenize(a) => commands::tokenize::run(a),
        Command::Detokenize(a) => commands::detokenize::run(a),
        Command::Sample(a) => commands::sample::run(a),
        Command::Metrics(a) => commands::metrics::run(a),
        Command::Shapes(a) => commands::shapes::run(a),
        Command::Render(a) => commands::render::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Train(a) => commands::train::run(*a),
        Command::Generate(a) => commands::generate::run(*a),
        Command::Inpaint(a) => commands::inpaint::run(*a),
        Command::Eval(a) => commands::eval::run(*a),
        Command::Validate(a) => commands::validate::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Average(a) => commands::average::run(a),
        Command::Import(a) => commands::import::run(a),
        Command::Official(o) => commands::official::run(o),
        Command::Info(a) => commands::info::run(a),
        Command::Bench(b) => commands::bench::run(b),
    };
    let result = on_rayon_worker(run);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// clap's own consistency checks over every subcommand, with the global flags propagated: a
    /// global flag named like a subcommand's own (`export --precision`) fails here, not at run time.
    #[test]
    fn the_command_line_is_consistent() {
        super::Cli::command().debug_assert();
    }
}
