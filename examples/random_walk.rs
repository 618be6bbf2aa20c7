//! One navigation episode with a uniformly random policy, printing the
//! reward and the distance to the goal at every step.
//!
//! ```text
//! cargo run --release --example random_walk -- [SEED]
//! ```

use aifnav::env::{EnvBuilder, ResetOptions, Task, World};
use rand::{Rng, SeedableRng};

fn main() -> anyhow::Result<()> {
    let seed: u64 = std::env::args().nth(1).map_or(Ok(0), |s| s.parse())?;
    let mut env = EnvBuilder::new(World::builtin("squares")?)
        .task(Task::Navigation)
        .build()?;
    let (_, info) = env.reset(Some(seed), ResetOptions::default())?;
    println!(
        "start ({:.2}, {:.2})  goal ({:.2}, {:.2})  distance {:.3} m",
        info.pose.x,
        info.pose.y,
        info.goal.unwrap().x,
        info.goal.unwrap().y,
        info.distance.unwrap()
    );
    let mut policy = rand::rngs::StdRng::seed_from_u64(seed);
    let mut total = 0.0;
    println!("{:>4} {:>8} {:>10}", "step", "reward", "distance");
    loop {
        let a = [
            policy.random_range(-1.0..=1.0),
            policy.random_range(-1.0..=1.0),
        ];
        let step = env.step(env.action_from_normalized(&a)?)?;
        total += step.reward;
        println!(
            "{:>4} {:>8.3} {:>10.3}",
            step.info.step,
            step.reward,
            step.info.distance.unwrap()
        );
        if step.terminated || step.truncated {
            println!(
                "{} after {} steps, return {total:.3}",
                if step.terminated {
                    "reached the goal"
                } else {
                    "truncated"
                },
                step.info.step
            );
            break;
        }
    }
    Ok(())
}
