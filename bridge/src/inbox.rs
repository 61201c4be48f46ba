//! What Zenoh's threads hand to the bridge's own thread, which alone holds
//! the iceoryx2 ports (they are not shared between threads): a queue, and
//! an eventfd that the thread waits on beside its listeners.

use std::collections::VecDeque;
use std::sync::Mutex;

pub struct Inbox<T> {
    queue: Mutex<VecDeque<T>>,
    fd: i32,
}

impl<T> Inbox<T> {
    pub fn new() -> std::io::Result<Self> {
        // SAFETY: creates a descriptor this value owns (closed on drop).
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Self {
            queue: Mutex::new(VecDeque::new()),
            fd,
        })
    }

    /// Queues `t` and wakes the bridge's thread.
    pub fn push(&self, t: T) {
        self.queue
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push_back(t);
        let one: u64 = 1;
        // SAFETY: writes 8 bytes we own to our eventfd; a full counter
        // (never, at 2^64 − 2) would only skip a wake-up already pending.
        unsafe { libc::write(self.fd, (&one as *const u64).cast(), 8) };
    }

    /// Everything queued, oldest first (and the wake-up reset).
    pub fn take(&self) -> VecDeque<T> {
        let mut n: u64 = 0;
        // SAFETY: reads 8 bytes into a u64 we own; EAGAIN when nothing came.
        unsafe { libc::read(self.fd, (&mut n as *mut u64).cast(), 8) };
        std::mem::take(&mut *self.queue.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// The descriptor to wait on (readable when something was queued).
    pub fn fd(&self) -> i32 {
        self.fd
    }
}

impl<T> Drop for Inbox<T> {
    fn drop(&mut self) {
        // SAFETY: our own descriptor, closed once.
        unsafe { libc::close(self.fd) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flock_transport::wait::wait_readable;

    #[test]
    fn a_push_from_another_thread_wakes_the_waiter_in_order() {
        let inbox = std::sync::Arc::new(Inbox::new().unwrap());
        assert_eq!(wait_readable(&[inbox.fd()], 1_000_000).unwrap(), [false]);
        let other = inbox.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(20));
            other.push(1);
            other.push(2);
        });
        assert_eq!(
            wait_readable(&[inbox.fd()], 10_000_000_000).unwrap(),
            [true]
        );
        t.join().unwrap();
        assert_eq!(inbox.take(), [1, 2]);
        assert_eq!(
            wait_readable(&[inbox.fd()], 1_000_000).unwrap(),
            [false],
            "taken: not readable"
        );
    }
}
